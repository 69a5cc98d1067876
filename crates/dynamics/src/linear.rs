//! Linear time-invariant plants `xdot = A x + B u` for the known-answer problems (SPEC §8).

use nalgebra::{SMatrix, SVector};

use crate::error::Result;
use crate::reference::check_finite;
use crate::system::ControlAffine;

/// A linear plant `xdot = A x + B u` as a control-affine system: `f(x) = A x`, `g(x) = B`.
/// Units are those of the problem (`A` in 1/s). Entries are checked finite at construction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearSystem<const N: usize, const M: usize> {
    a: SMatrix<f64, N, N>,
    b: SMatrix<f64, N, M>,
}

impl<const N: usize, const M: usize> LinearSystem<N, M> {
    /// Validated constructor.
    ///
    /// # Errors
    /// [`crate::Error::InvalidParameter`] (`a[i,j]` or `b[i,j]`, 1-based) for a non-finite
    /// entry.
    pub fn new(a: SMatrix<f64, N, N>, b: SMatrix<f64, N, M>) -> Result<Self> {
        check_finite("a", &a)?;
        check_finite("b", &b)?;
        Ok(Self { a, b })
    }

    /// State matrix `A` (N × N).
    #[must_use]
    pub fn a(&self) -> &SMatrix<f64, N, N> {
        &self.a
    }

    /// Input matrix `B` (N × M).
    #[must_use]
    pub fn b(&self) -> &SMatrix<f64, N, M> {
        &self.b
    }
}

impl<const N: usize, const M: usize> ControlAffine<N, M> for LinearSystem<N, M> {
    fn f(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        self.a * x
    }

    fn g(&self, _x: &SVector<f64, N>) -> SMatrix<f64, N, M> {
        self.b
    }
}
