//! Online identification of a plant scenario's model (`[identification]`): the regressor of a
//! kind that is linear in its parameters, carried behind the plant's pointer
//! ([`DynRegressor`]) with its parameter count known at run time, so that the experiment layer
//! keeps one controller per size and compiles the estimator once per regressor size
//! ([`BuiltPlant::visit_identified`](super::BuiltPlant::visit_identified)).
//!
//! The linear kind is linear in the parameters of its actuated rows ([`LinearActuated`]).

use std::collections::BTreeSet;
use std::sync::{Mutex, OnceLock};

use control::Linearise;
use dynamics::{ControlAffine, LinearInParameters, LinearSystem};
use nalgebra::{SMatrix, SVector};

use super::spec::{built_identifiable, BuiltPlant, DynPlant, SupportedSize};

/// A plant's regressor with its parameter count known at run time (the object behind
/// [`DynPlant`]'s pointer; [`LinearInParameters`] of `DynPlant` reads it at the estimator's
/// size).
#[doc(hidden)]
pub trait DynRegressor<const N: usize, const M: usize>: Send + Sync {
    /// The parameter names (their count is the regressor's size).
    fn names(&self) -> Vec<&'static str>;
    /// `θ`.
    fn theta(&self) -> Vec<f64>;
    /// `Y_a(x)` (M × K, column-major) into `out`.
    fn fill_a(&self, x: &SVector<f64, N>, out: &mut [f64]);
    /// `Y_b(x)` into `out`.
    fn fill_b(&self, x: &SVector<f64, N>, out: &mut [f64]);
    /// The plant with parameters `theta`, as a [`DynPlant`] with its regressor.
    fn with_theta(&self, theta: &[f64]) -> dynamics::Result<DynPlant<N, M>>;
    /// [`LinearInParameters::project_physical`].
    fn project(&self, theta: &mut [f64], margin: f64) -> bool;
}

/// A plant and its regressor of `K` parameters.
pub(crate) struct Erased<P, const K: usize>(pub(crate) P);

fn count_error(got: usize, expected: usize) -> dynamics::Error {
    dynamics::Error::ParameterCount {
        what: "regression parameters".into(),
        expected,
        got,
    }
}

impl<P, const N: usize, const M: usize, const K: usize> DynRegressor<N, M> for Erased<P, K>
where
    P: Linearise<N, M> + LinearInParameters<N, M, K> + Clone + Send + Sync + 'static,
{
    fn names(&self) -> Vec<&'static str> {
        self.0.parameter_names().to_vec()
    }
    fn theta(&self) -> Vec<f64> {
        self.0.parameters().as_slice().to_vec()
    }
    fn fill_a(&self, x: &SVector<f64, N>, out: &mut [f64]) {
        out.copy_from_slice(self.0.regressor_a(x).as_slice());
    }
    fn fill_b(&self, x: &SVector<f64, N>, out: &mut [f64]) {
        out.copy_from_slice(self.0.regressor_b(x).as_slice());
    }
    fn with_theta(&self, theta: &[f64]) -> dynamics::Result<DynPlant<N, M>> {
        if theta.len() != K {
            return Err(count_error(theta.len(), K));
        }
        let p = self
            .0
            .with_parameters(&SVector::<f64, K>::from_column_slice(theta))?;
        DynPlant::identifiable::<P, K>(p).map_err(|_| dynamics::Error::InvalidParameter {
            name: "regression parameters".into(),
            value: f64::NAN,
            reason: "the plant they describe has no finite linearisation at the origin",
        })
    }
    fn project(&self, theta: &mut [f64], margin: f64) -> bool {
        if theta.len() != K {
            return false;
        }
        let mut v = SVector::<f64, K>::from_column_slice(theta);
        let changed = self.0.project_physical(&mut v, margin);
        theta.copy_from_slice(v.as_slice());
        changed
    }
}

/// The plant behind the pointer is linear in `K` parameters when its regressor has `K` of
/// them; at any other `K` (never built: [`BuiltPlant::visit_identified`] dispatches on the
/// regressor's own size) the names are `?`, `θ` NaN and every replacement refused.
impl<const N: usize, const M: usize, const K: usize> LinearInParameters<N, M, K>
    for DynPlant<N, M>
{
    fn parameter_names(&self) -> [&'static str; K] {
        let names = self
            .regressor()
            .map(DynRegressor::names)
            .unwrap_or_default();
        std::array::from_fn(|i| names.get(i).copied().unwrap_or("?"))
    }
    fn parameters(&self) -> SVector<f64, K> {
        match self.regressor().map(DynRegressor::theta) {
            Some(t) if t.len() == K => SVector::from_column_slice(&t),
            _ => SVector::from_element(f64::NAN),
        }
    }
    fn with_parameters(&self, theta: &SVector<f64, K>) -> dynamics::Result<Self> {
        match self.regressor() {
            Some(r) => r.with_theta(theta.as_slice()),
            None => Err(count_error(K, 0)),
        }
    }
    fn regressor_a(&self, x: &SVector<f64, N>) -> SMatrix<f64, M, K> {
        let mut y = SMatrix::<f64, M, K>::zeros();
        if let Some(r) = self.regressor().filter(|r| r.names().len() == K) {
            r.fill_a(x, y.as_mut_slice());
        }
        y
    }
    fn regressor_b(&self, x: &SVector<f64, N>) -> SMatrix<f64, M, K> {
        let mut y = SMatrix::<f64, M, K>::zeros();
        if let Some(r) = self.regressor().filter(|r| r.names().len() == K) {
            r.fill_b(x, y.as_mut_slice());
        }
        y
    }
    fn project_physical(&self, theta: &mut SVector<f64, K>, margin: f64) -> bool {
        self.regressor()
            .is_some_and(|r| r.project(theta.as_mut_slice(), margin))
    }
}

/// `name` as a `&'static str`, each distinct name stored once for the process (the regressor
/// names of the linear kind are made at run time; [`LinearInParameters`] hands out static
/// ones).
#[doc(hidden)]
pub fn interned(name: String) -> &'static str {
    static NAMES: OnceLock<Mutex<BTreeSet<&'static str>>> = OnceLock::new();
    let Ok(mut set) = NAMES.get_or_init(|| Mutex::new(BTreeSet::new())).lock() else {
        return "?";
    };
    if let Some(s) = set.get(name.as_str()) {
        return s;
    }
    let s: &'static str = Box::leak(name.into_boxed_str());
    set.insert(s);
    s
}

/// The determinant of a square matrix of any size.
fn det<const M: usize>(m: &SMatrix<f64, M, M>) -> f64 {
    nalgebra::DMatrix::from_column_slice(M, M, m.as_slice()).determinant()
}

/// A linear plant `xdot = A x + B u` whose input acts on its last `M` states only
/// (`B = [0; B₂]`, `B₂` invertible), written as the plant's actuated rows solved for the
/// input: with `v` the last `M` states,
///
/// ```text
/// u = B₂⁻¹ v̇ − B₂⁻¹ A_v x = d/dt [mass · v] + force · x,
/// ```
///
/// linear in `θ = (mass = B₂⁻¹, force = −B₂⁻¹ A_v)` (`M² + M N` parameters, named `mass.i.j`
/// and `force.i.j` by rows, 1-based): `Y_a θ = mass · v`, `Y_b θ = force · x`. For the
/// mass-spring-damper `m q̈ + c q̇ + k q = u` that is `(m, k, c)`. The unactuated rows
/// (`q̇ = A_q x`, the kinematics) are the model's and are not identified.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearActuated<const N: usize, const M: usize> {
    system: LinearSystem<N, M>,
}

impl<const N: usize, const M: usize> LinearActuated<N, M> {
    /// `system` when its input acts on its last `M` states only, through an invertible `B₂`.
    #[must_use]
    pub fn of(system: &LinearSystem<N, M>) -> Option<Self> {
        let b = system.b();
        let unactuated_zero = (0..N - M).all(|i| (0..M).all(|j| b[(i, j)] == 0.0));
        let b2 = b.fixed_view::<M, M>(N - M, 0).into_owned();
        let invertible = b2
            .try_inverse()
            .is_some_and(|inv| inv.iter().all(|v| v.is_finite()))
            && det(&b2).abs() > 1e-12 * b2.amax().powi(M as i32);
        (unactuated_zero && invertible).then_some(Self { system: *system })
    }

    /// The linear system.
    #[must_use]
    pub fn system(&self) -> &LinearSystem<N, M> {
        &self.system
    }

    /// `(mass, force)` of the module's form.
    fn split(&self) -> (SMatrix<f64, M, M>, SMatrix<f64, M, N>) {
        let b2 = self.system.b().fixed_view::<M, M>(N - M, 0).into_owned();
        let mass = b2.try_inverse().unwrap_or_else(SMatrix::zeros);
        let a_v = self.system.a().fixed_view::<M, N>(N - M, 0).into_owned();
        (mass, -(mass * a_v))
    }

    #[doc(hidden)]
    pub fn names(&self) -> Vec<&'static str> {
        let mut names = Vec::with_capacity(M * M + M * N);
        for i in 0..M {
            for j in 0..M {
                names.push(interned(format!("mass.{}.{}", i + 1, j + 1)));
            }
        }
        for i in 0..M {
            for j in 0..N {
                names.push(interned(format!("force.{}.{}", i + 1, j + 1)));
            }
        }
        names
    }

    fn theta(&self) -> Vec<f64> {
        let (mass, force) = self.split();
        let mut t = Vec::with_capacity(M * M + M * N);
        for i in 0..M {
            t.extend((0..M).map(|j| mass[(i, j)]));
        }
        for i in 0..M {
            t.extend((0..N).map(|j| force[(i, j)]));
        }
        t
    }

    /// The system of `theta` (the unactuated rows kept).
    fn with_theta(&self, theta: &[f64]) -> dynamics::Result<Self> {
        let k = M * M + M * N;
        if theta.len() != k {
            return Err(count_error(theta.len(), k));
        }
        if let Some(i) = theta.iter().position(|v| !v.is_finite()) {
            return Err(dynamics::Error::InvalidParameter {
                name: self.names()[i].to_string(),
                value: theta[i],
                reason: "must be finite",
            });
        }
        let mass = SMatrix::<f64, M, M>::from_fn(|i, j| theta[i * M + j]);
        let force = SMatrix::<f64, M, N>::from_fn(|i, j| theta[M * M + i * N + j]);
        let Some(b2) = mass.try_inverse() else {
            return Err(dynamics::Error::InvalidParameter {
                name: "mass".into(),
                value: det(&mass),
                reason: "the mass matrix (B₂⁻¹) must be invertible (the value is its determinant)",
            });
        };
        let mut a = *self.system.a();
        let mut b = *self.system.b();
        a.fixed_view_mut::<M, N>(N - M, 0)
            .copy_from(&(-(b2 * force)));
        b.fixed_view_mut::<M, M>(N - M, 0).copy_from(&b2);
        let system = LinearSystem::new(a, b)?;
        Self::of(&system).ok_or(dynamics::Error::InvalidParameter {
            name: "mass".into(),
            value: det(&mass),
            reason: "the mass matrix (B₂⁻¹) is numerically singular (the value is its determinant)",
        })
    }

    /// Non-finite entries are replaced by this plant's; a mass matrix whose determinant has
    /// the other sign than this plant's, or is below `margin` times its magnitude, is replaced
    /// by this plant's (the set of invertible mass matrices is not convex: no nearest point).
    fn project(&self, theta: &mut [f64], margin: f64) -> bool {
        let own = self.theta();
        if theta.len() != own.len() {
            return false;
        }
        let mut changed = false;
        for (v, o) in theta.iter_mut().zip(&own) {
            if !v.is_finite() {
                *v = *o;
                changed = true;
            }
        }
        let det = |t: &[f64]| det(&SMatrix::<f64, M, M>::from_fn(|i, j| t[i * M + j]));
        let (d, d0) = (det(theta), det(&own));
        let margin = if margin.is_finite() {
            margin.clamp(1e-9, 0.999)
        } else {
            1e-3
        };
        if d * d0.signum() < margin * d0.abs() {
            theta[..M * M].copy_from_slice(&own[..M * M]);
            changed = true;
        }
        changed
    }
}

impl<const N: usize, const M: usize> ControlAffine<N, M> for LinearActuated<N, M> {
    fn f(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        self.system.f(x)
    }
    fn g(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, M> {
        self.system.g(x)
    }
    fn xdot(&self, x: &SVector<f64, N>, u: &SVector<f64, M>) -> SVector<f64, N> {
        self.system.xdot(x, u)
    }
    fn g_plus(&self, x: &SVector<f64, N>) -> dynamics::Result<SMatrix<f64, M, N>> {
        self.system.g_plus(x)
    }
}

impl<const N: usize, const M: usize> Linearise<N, M> for LinearActuated<N, M> {
    fn linearisation_at_origin(&self) -> control::Result<(SMatrix<f64, N, N>, SMatrix<f64, N, M>)> {
        Ok((*self.system.a(), *self.system.b()))
    }
}

/// The linear kind's [`LinearInParameters`] at the sizes the build supports (`K = M² + M N`
/// needs a literal per size in stable Rust).
macro_rules! linear_in_parameters {
    ($(($n:literal, $m:literal, $k:literal)),* $(,)?) => {
        $(
            impl LinearInParameters<$n, $m, $k> for LinearActuated<$n, $m> {
                fn parameter_names(&self) -> [&'static str; $k] {
                    let names = self.names();
                    std::array::from_fn(|i| names[i])
                }
                fn parameters(&self) -> SVector<f64, $k> {
                    SVector::from_column_slice(&self.theta())
                }
                fn with_parameters(&self, theta: &SVector<f64, $k>) -> dynamics::Result<Self> {
                    self.with_theta(theta.as_slice())
                }
                fn regressor_a(&self, x: &SVector<f64, $n>) -> SMatrix<f64, $m, $k> {
                    let mut y = SMatrix::<f64, $m, $k>::zeros();
                    for i in 0..$m {
                        for j in 0..$m {
                            y[(i, i * $m + j)] = x[$n - $m + j];
                        }
                    }
                    y
                }
                fn regressor_b(&self, x: &SVector<f64, $n>) -> SMatrix<f64, $m, $k> {
                    let mut y = SMatrix::<f64, $m, $k>::zeros();
                    for i in 0..$m {
                        for j in 0..$n {
                            y[(i, $m * $m + i * $n + j)] = x[j];
                        }
                    }
                    y
                }
                fn project_physical(&self, theta: &mut SVector<f64, $k>, margin: f64) -> bool {
                    self.project(theta.as_mut_slice(), margin)
                }
            }
        )*

        /// The linear plant at its size, with its regressor.
        pub(crate) fn linear_built<const N: usize, const M: usize>(
            plant: LinearActuated<N, M>,
        ) -> Result<BuiltPlant, String>
        where
            DynPlant<N, M>: SupportedSize,
        {
            let any: &dyn std::any::Any = &plant;
            $(
                if let Some(p) = any.downcast_ref::<LinearActuated<$n, $m>>() {
                    return built_identifiable::<_, $n, $m, $k>(*p);
                }
            )*
            super::spec::built::<_, N, M>(plant.system)
        }
    };
}

linear_in_parameters!(
    (1, 1, 2),
    (2, 1, 3),
    (3, 1, 4),
    (4, 1, 5),
    (4, 2, 12),
    (6, 3, 27),
    (8, 4, 48),
);
