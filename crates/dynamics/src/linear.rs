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

impl<const N: usize, const M: usize> crate::NamedParameters for LinearSystem<N, M> {
    /// `A.i.j` (row `i`, column `j`, from 1) row by row, then `B.i.j` row by row.
    fn parameter_names(&self) -> Vec<String> {
        let mut names = Vec::with_capacity(N * (N + M));
        for i in 1..=N {
            for j in 1..=N {
                names.push(format!("A.{i}.{j}"));
            }
        }
        for i in 1..=N {
            for j in 1..=M {
                names.push(format!("B.{i}.{j}"));
            }
        }
        names
    }

    fn parameter_values(&self) -> Vec<f64> {
        let a = (0..N).flat_map(|i| (0..N).map(move |j| (i, j)));
        let b = (0..N).flat_map(|i| (0..M).map(move |j| (i, j)));
        a.map(|ij| self.a[ij])
            .chain(b.map(|ij| self.b[ij]))
            .collect()
    }

    /// The system with these entries (validated).
    ///
    /// # Errors
    /// [`crate::Error::ParameterCount`] unless there are `N (N + M)` values;
    /// [`crate::Error::InvalidParameter`] naming the first non-finite entry (`A.i.j`, `B.i.j`).
    fn with_parameter_values(&self, values: &[f64]) -> Result<Self> {
        crate::named::check_count(values, N * (N + M))?;
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return Err(crate::Error::InvalidParameter {
                name: self.parameter_names()[k].clone(),
                value: values[k],
                reason: "matrix entries must be finite",
            });
        }
        let a = SMatrix::<f64, N, N>::from_row_slice(&values[..N * N]);
        let b = SMatrix::<f64, N, M>::from_row_slice(&values[N * N..]);
        Self::new(a, b)
    }
}
