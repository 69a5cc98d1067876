//! Plants given as functions on slices, for a binding to another language (the Python
//! package's `prescribed.Plant(f, g, n, m, parameters=…, regressor=…, linearisation=…)`): the
//! dynamics as functions of the state and the parameters, and optionally
//!
//! - a **regressor** for online identification (`[identification]`): the plant is linear in
//!   its parameters `θ` in the form of [`dynamics::LinearInParameters`],
//!   `u = d/dt [Y_a(x) θ] + Y_b(x) θ` whenever `ẋ = f(x, θ) + g(x, θ) u`, with `Y_a`, `Y_b`
//!   of M × K entries; the identified model is the same functions at the estimate `θ̂`,
//!   kept inside a box of bounds (the estimator's physical set);
//! - an **analytic linearisation** at the origin (the LQR start and the basis pre-flight), in
//!   place of the central difference.
//!
//! [`fn_plant_with`] builds the plant at its size; the size is known at run time only, so the
//! regressor's parameter count is too ([`super::BuiltPlant::visit_identified`] dispatches on
//! it).

use std::sync::Arc;

use control::Linearise;
use dynamics::ControlAffine;
use nalgebra::{SMatrix, SVector};

use super::identify::{interned, DynRegressor};
use super::spec::{BuiltPlant, DynPlant, SupportedSize};

/// The functions of a plant of callbacks. Every matrix is a slice by rows. `None`: the call
/// failed (the binding keeps the reason and reports it after the run); the plant then answers
/// NaN there, which the simulator ends the run on.
pub trait SliceDynamics: Send + Sync {
    /// `f(x, θ)`: N values.
    fn f(&self, x: &[f64], theta: &[f64]) -> Option<Vec<f64>>;
    /// `g(x, θ)`: N × M values.
    fn g(&self, x: &[f64], theta: &[f64]) -> Option<Vec<f64>>;
    /// `(Y_a(x), Y_b(x))`, each M × K values. Called only for a plant built with
    /// [`FnIdentification`]. Default: none.
    fn regressor(&self, x: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        let _ = x;
        None
    }
    /// `(A, B)` at `x = 0`, `u = 0` for `θ`: N × N and N × M values. Called only with
    /// [`FnLinearisation::Given`]. Default: none.
    fn linearisation(&self, theta: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        let _ = theta;
        None
    }
}

/// How a plant of callbacks is linearised at the origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FnLinearisation {
    /// Central differences of `f + g u` with this step (in the units of `x` and `u`;
    /// [`control::initial::LINEARISE_STEP`] is the library's default).
    CentralDifference {
        /// The step `h`, finite and positive.
        step: f64,
    },
    /// [`SliceDynamics::linearisation`].
    Given,
}

impl Default for FnLinearisation {
    /// Central differences with [`control::initial::LINEARISE_STEP`].
    fn default() -> Self {
        Self::CentralDifference {
            step: control::initial::LINEARISE_STEP,
        }
    }
}

/// What online identification of a plant of callbacks needs besides its regressor: the names
/// of the parameters and the box the estimate is kept in.
#[derive(Debug, Clone, PartialEq)]
pub struct FnIdentification {
    /// One name per parameter (the `identification` summary's `names`).
    pub names: Vec<String>,
    /// Lower bounds, one per parameter (`-inf`: none).
    pub lower: Vec<f64>,
    /// Upper bounds, one per parameter (`inf`: none).
    pub upper: Vec<f64>,
}

/// A plant of callbacks: its size, functions, parameters and options.
#[derive(Clone)]
pub struct FnPlantSpec {
    /// States.
    pub n: usize,
    /// Inputs.
    pub m: usize,
    /// The functions.
    pub dynamics: Arc<dyn SliceDynamics>,
    /// `θ`, handed to every call (empty: none).
    pub theta: Vec<f64>,
    /// How the plant is linearised at the origin.
    pub linearisation: FnLinearisation,
    /// `Some`: the plant is linear in `θ` with [`SliceDynamics::regressor`], and can be
    /// identified online.
    pub identification: Option<FnIdentification>,
}

impl std::fmt::Debug for FnPlantSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FnPlantSpec")
            .field("n", &self.n)
            .field("m", &self.m)
            .field("theta", &self.theta)
            .field("linearisation", &self.linearisation)
            .field("identification", &self.identification)
            .finish_non_exhaustive()
    }
}

/// The plant of `spec` at its size.
///
/// # Errors
/// A size this build does not support; `θ` not finite; the identification's names or bounds
/// not one per parameter, a bound that excludes `θ` itself; the linearisation's error (a
/// given linearisation of the wrong size or not finite, a step that is not positive).
pub fn fn_plant_with(spec: FnPlantSpec) -> Result<BuiltPlant, String> {
    if let Some(k) = spec.theta.iter().position(|v| !v.is_finite()) {
        return Err(format!(
            "parameter {} is {:?}: parameters must be finite",
            k + 1,
            spec.theta[k]
        ));
    }
    if let FnLinearisation::CentralDifference { step } = spec.linearisation {
        if !(step.is_finite() && step > 0.0) {
            return Err(format!(
                "linearisation: the central-difference step must be finite and > 0, got {step:?}"
            ));
        }
    }
    if let Some(id) = &spec.identification {
        check_identification(id, &spec.theta)?;
    }
    macro_rules! at_sizes {
        ($(($n:literal, $m:literal)),* $(,)?) => {
            match (spec.n, spec.m) {
                $(($n, $m) => at_size::<$n, $m>(spec),)*
                (n, m) => Err(format!(
                    "a plant of functions with {n} states and {m} inputs: this build runs the sizes (states x inputs) {}",
                    super::SUPPORTED_SIZES
                        .iter()
                        .map(|(n, m)| format!("{n}x{m}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )),
            }
        };
    }
    at_sizes!((1, 1), (2, 1), (3, 1), (4, 1), (4, 2), (6, 3), (8, 4))
}

fn check_identification(id: &FnIdentification, theta: &[f64]) -> Result<(), String> {
    let k = theta.len();
    if k == 0 {
        return Err("regressor: a plant identified online needs its parameters θ".into());
    }
    for (what, len) in [
        ("names", id.names.len()),
        ("lower bounds", id.lower.len()),
        ("upper bounds", id.upper.len()),
    ] {
        if len != k {
            return Err(format!(
                "regressor: {len} {what} for {k} parameters (one per parameter)"
            ));
        }
    }
    for (((name, lo), hi), v) in id.names.iter().zip(&id.lower).zip(&id.upper).zip(theta) {
        if lo.is_nan() || hi.is_nan() || !(lo <= v && v <= hi) {
            return Err(format!(
                "bounds of `{name}`: [{lo:?}, {hi:?}] must hold its value {v:?}"
            ));
        }
    }
    Ok(())
}

fn at_size<const N: usize, const M: usize>(spec: FnPlantSpec) -> Result<BuiltPlant, String>
where
    DynPlant<N, M>: SupportedSize,
{
    let plant = FnPlant::<N, M> {
        dynamics: spec.dynamics,
        theta: spec.theta.into(),
        linearisation: spec.linearisation,
    };
    let built = match spec.identification {
        None => DynPlant::new(plant),
        Some(id) => {
            let regressor = FnRegressor {
                plant: plant.clone(),
                names: Arc::new(id.names.into_iter().map(interned).collect()),
                lower: id.lower.into(),
                upper: id.upper.into(),
            };
            DynPlant::with_dyn_regressor(plant, Arc::new(regressor))
        }
    };
    built
        .map(SupportedSize::into_built)
        .map_err(|e| format!("linearisation at the origin: {e}"))
}

/// The plant of [`FnPlantSpec`] at size `(N, M)`: a result of the wrong length, or a failed
/// call, is NaN.
#[derive(Clone)]
struct FnPlant<const N: usize, const M: usize> {
    dynamics: Arc<dyn SliceDynamics>,
    theta: Arc<[f64]>,
    linearisation: FnLinearisation,
}

impl<const N: usize, const M: usize> ControlAffine<N, M> for FnPlant<N, M> {
    fn f(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        match self.dynamics.f(x.as_slice(), &self.theta) {
            Some(v) if v.len() == N => SVector::from_column_slice(&v),
            _ => SVector::from_element(f64::NAN),
        }
    }
    fn g(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, M> {
        match self.dynamics.g(x.as_slice(), &self.theta) {
            Some(v) if v.len() == N * M => SMatrix::from_row_slice(&v),
            _ => SMatrix::from_element(f64::NAN),
        }
    }
}

impl<const N: usize, const M: usize> Linearise<N, M> for FnPlant<N, M> {
    fn linearisation_at_origin(&self) -> control::Result<(SMatrix<f64, N, N>, SMatrix<f64, N, M>)> {
        let (a, b) = match self.linearisation {
            FnLinearisation::CentralDifference { step } => {
                dynamics::linearise(self, &SVector::zeros(), &SVector::zeros(), step)?
            }
            FnLinearisation::Given => {
                let invalid = |reason: String| control::Error::InvalidSetting {
                    name: "linearisation".into(),
                    field: Some(control::Field::key("linearisation")),
                    value: f64::NAN,
                    reason,
                };
                let (a, b) = self
                    .dynamics
                    .linearisation(&self.theta)
                    .ok_or_else(|| invalid("the given linearisation failed".into()))?;
                if a.len() != N * N || b.len() != N * M {
                    return Err(invalid(format!(
                        "(A, B) have {} and {} entries, expected {} (N × N) and {} (N × M)",
                        a.len(),
                        b.len(),
                        N * N,
                        N * M
                    )));
                }
                (SMatrix::from_row_slice(&a), SMatrix::from_row_slice(&b))
            }
        };
        if let Some(v) = a.iter().chain(b.iter()).find(|v| !v.is_finite()) {
            return Err(control::Error::InvalidSetting {
                name: "linearisation".into(),
                field: Some(control::Field::key("linearisation")),
                value: *v,
                reason: "the linearisation at the origin is not finite".into(),
            });
        }
        Ok((a, b))
    }
}

/// The regressor of a plant of callbacks, its parameter count known at run time.
struct FnRegressor<const N: usize, const M: usize> {
    plant: FnPlant<N, M>,
    names: Arc<Vec<&'static str>>,
    lower: Arc<[f64]>,
    upper: Arc<[f64]>,
}

impl<const N: usize, const M: usize> FnRegressor<N, M> {
    /// `Y_a` (`part` 0) or `Y_b` (1) at `x`, column-major into `out` (M × K); NaN when the
    /// call fails or returns the wrong number of values.
    fn fill(&self, x: &SVector<f64, N>, out: &mut [f64], part: usize) {
        let k = self.names.len();
        let got = self.plant.dynamics.regressor(x.as_slice());
        let rows = got
            .map(|(a, b)| if part == 0 { a } else { b })
            .filter(|v| v.len() == M * k && out.len() == M * k);
        match rows {
            Some(v) => {
                for i in 0..M {
                    for j in 0..k {
                        out[j * M + i] = v[i * k + j];
                    }
                }
            }
            None => out.fill(f64::NAN),
        }
    }
}

impl<const N: usize, const M: usize> DynRegressor<N, M> for FnRegressor<N, M> {
    fn names(&self) -> Vec<&'static str> {
        self.names.to_vec()
    }
    fn theta(&self) -> Vec<f64> {
        self.plant.theta.to_vec()
    }
    fn fill_a(&self, x: &SVector<f64, N>, out: &mut [f64]) {
        self.fill(x, out, 0);
    }
    fn fill_b(&self, x: &SVector<f64, N>, out: &mut [f64]) {
        self.fill(x, out, 1);
    }
    fn with_theta(&self, theta: &[f64]) -> dynamics::Result<DynPlant<N, M>> {
        let k = self.names.len();
        if theta.len() != k {
            return Err(dynamics::Error::ParameterCount {
                what: "regression parameters".into(),
                expected: k,
                got: theta.len(),
            });
        }
        for (i, v) in theta.iter().enumerate() {
            if !(v.is_finite() && self.lower[i] <= *v && *v <= self.upper[i]) {
                return Err(dynamics::Error::InvalidParameter {
                    name: self.names[i].to_string(),
                    value: *v,
                    reason: "must be finite and inside its bounds",
                });
            }
        }
        let plant = FnPlant::<N, M> {
            theta: theta.into(),
            ..self.plant.clone()
        };
        let regressor = FnRegressor {
            plant: plant.clone(),
            names: self.names.clone(),
            lower: self.lower.clone(),
            upper: self.upper.clone(),
        };
        DynPlant::with_dyn_regressor(plant, Arc::new(regressor)).map_err(|_| {
            dynamics::Error::InvalidParameter {
                name: "regression parameters".into(),
                value: f64::NAN,
                reason: "the plant they describe has no finite linearisation at the origin",
            }
        })
    }
    /// Non-finite entries are replaced by this plant's, the others clipped into their bounds
    /// (the box is the physical set: `margin` is not used).
    fn project(&self, theta: &mut [f64], _margin: f64) -> bool {
        if theta.len() != self.names.len() {
            return false;
        }
        let mut changed = false;
        for (i, v) in theta.iter_mut().enumerate() {
            let new = if v.is_finite() {
                v.clamp(self.lower[i], self.upper[i])
            } else {
                self.plant.theta[i]
            };
            if new.to_bits() != v.to_bits() {
                *v = new;
                changed = true;
            }
        }
        changed
    }
}
