//! Plant kinds: what a `[plant]` or `[model]` table with a `kind` key describes, each naming
//! its parameters once ([`PlantSpec`]), and the sizes the experiment layer is compiled for
//! ([`BuiltPlant`], [`SupportedSize`]).

use std::collections::BTreeMap;
use std::fmt;
use std::sync::{Arc, OnceLock, RwLock};

use control::Linearise;
use dynamics::{ControlAffine, LinearInParameters, LinearSystem, ManipulatorParams};
use nalgebra::{SMatrix, SVector};
use serde::de::DeserializeOwned;

/// A plant kind of a scenario file: its parameters by name, and the plant it builds.
///
/// Implement it on the table's own type (a `serde` struct of the `[plant]` keys other than
/// `kind`) and register it once with [`register`]; from then on `[plant] kind = "<KIND>"`
/// works in scenario files, `cargo xtask run`, `sweep` and Monte Carlo (which spreads the
/// parameters by their [`parameter_names`](PlantSpec::parameter_names)).
pub trait PlantSpec: fmt::Debug + Send + Sync + 'static {
    /// The `kind` of the table (`"linear"`, `"manipulator2"`, or the user's own).
    fn kind(&self) -> &'static str;
    /// The names of the parameters (dotted below `plant.`, 1-based indices: `A.1.2`,
    /// `links.2.mass`), in a fixed order: the order of [`parameters`](PlantSpec::parameters)
    /// and of the Monte Carlo draws.
    fn parameter_names(&self) -> Vec<String>;
    /// The parameter values, one per name.
    fn parameters(&self) -> Vec<f64>;
    /// This kind with `values` (one per name) in place of its parameters, checked.
    ///
    /// # Errors
    /// A message naming the parameter that is not valid.
    fn with_parameters(&self, values: &[f64]) -> Result<Box<dyn PlantSpec>, String>;
    /// The plant, checked, at its size.
    ///
    /// # Errors
    /// A message naming the setting that is not valid, or a size this build does not support.
    fn build(&self) -> Result<BuiltPlant, String>;
    /// The table as written (with its `kind`): what `metrics.json` records and a sweep's
    /// emitted files hold.
    fn to_table(&self) -> toml::Table;
    /// `true` when the state is `[q; q̇]` with one input per coordinate (`N = 2M`, the inputs
    /// acting on `q̈`): what the funnel guard assumes. Default: `true`.
    fn second_order(&self) -> bool {
        true
    }
    /// A copy.
    fn clone_box(&self) -> Box<dyn PlantSpec>;
}

impl Clone for Box<dyn PlantSpec> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// A reader of one kind's table (without its `kind` key).
type Reader = fn(toml::Table) -> Result<Box<dyn PlantSpec>, String>;

fn registry() -> &'static RwLock<BTreeMap<String, Reader>> {
    static REGISTRY: OnceLock<RwLock<BTreeMap<String, Reader>>> = OnceLock::new();
    REGISTRY.get_or_init(|| RwLock::new(BTreeMap::new()))
}

fn read_as<T: PlantSpec + DeserializeOwned>(
    table: toml::Table,
) -> Result<Box<dyn PlantSpec>, String> {
    let spec: T = toml::Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| e.message().trim().to_string())?;
    Ok(Box::new(spec))
}

/// Registers a user's plant kind under `kind` (one line, before the scenario is read):
/// `experiment::plant::register::<Satellite>("satellite")`. The table's keys other than `kind`
/// are deserialised into `T`. A name of a built-in kind (`linear`, `manipulator2`) is refused.
///
/// # Errors
/// The kind is built in, or registered already.
pub fn register<T: PlantSpec + DeserializeOwned>(kind: &str) -> Result<(), String> {
    if BUILTIN_KINDS.contains(&kind) {
        return Err(format!("`{kind}` is a built-in plant kind"));
    }
    let mut map = registry()
        .write()
        .map_err(|_| "the plant registry is poisoned".to_string())?;
    if map.contains_key(kind) {
        return Err(format!("plant kind `{kind}` is registered already"));
    }
    map.insert(kind.to_string(), read_as::<T>);
    Ok(())
}

/// The plant kinds every build knows.
pub const BUILTIN_KINDS: [&str; 5] = [
    "manipulator2",
    "linear",
    "pendulum",
    "planar_arm",
    "attitude",
];

/// Reads a `[plant]` / `[model]` table: `kind` (default `manipulator2`) and that kind's keys.
///
/// # Errors
/// `(key below the table, message)`: an unknown kind, or the kind's own refusal.
pub fn read_table(mut table: toml::Table) -> Result<Box<dyn PlantSpec>, (String, String)> {
    let kind = match table.remove("kind") {
        None => "manipulator2".to_string(),
        Some(toml::Value::String(s)) => s,
        Some(other) => {
            return Err((
                "kind".into(),
                format!("expected a string, got {}", other.type_str()),
            ))
        }
    };
    let err = |m: String| (String::new(), m);
    match kind.as_str() {
        "manipulator2" => read_as::<Manipulator2>(table).map_err(err),
        "linear" => read_as::<LinearSpec>(table).map_err(err),
        "pendulum" => read_as::<super::kinds::PendulumKind>(table).map_err(err),
        "planar_arm" => read_as::<super::kinds::PlanarArmKind>(table).map_err(err),
        "attitude" => read_as::<super::kinds::AttitudeKind>(table).map_err(err),
        other => {
            let reader = registry().read().ok().and_then(|m| m.get(other).copied());
            match reader {
                Some(read) => read(table).map_err(err),
                None => {
                    let mut known: Vec<String> =
                        BUILTIN_KINDS.iter().map(|s| (*s).to_string()).collect();
                    if let Ok(m) = registry().read() {
                        known.extend(m.keys().cloned());
                    }
                    Err((
                        "kind".into(),
                        format!(
                            "unknown plant kind `{other}`; known kinds: {} (a Rust plant of your own: experiment::plant::register)",
                            known.join(", ")
                        ),
                    ))
                }
            }
        }
    }
}

/// A plant behind a pointer, at its size, with its linearisation at the origin (for the LQR
/// start) computed once when it was built. The experiment layer is compiled once per size,
/// not once per kind: every kind of one size shares the same controller code.
#[derive(Clone)]
pub struct DynPlant<const N: usize, const M: usize> {
    inner: Arc<dyn ControlAffine<N, M> + Send + Sync>,
    linearisation: Arc<(SMatrix<f64, N, N>, SMatrix<f64, N, M>)>,
    /// The plant's regressor when it is linear in its parameters (what online
    /// identification needs), its parameter count known at run time.
    regressor: Option<Arc<dyn super::identify::DynRegressor<N, M>>>,
}

impl<const N: usize, const M: usize> fmt::Debug for DynPlant<N, M> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "DynPlant<{N}, {M}>")
    }
}

impl<const N: usize, const M: usize> DynPlant<N, M> {
    /// Wraps `plant`, linearised by its own [`Linearise`] (analytic where the plant has it, a
    /// central difference otherwise).
    ///
    /// # Errors
    /// The linearisation's error.
    pub fn new<P>(plant: P) -> control::Result<Self>
    where
        P: Linearise<N, M> + Send + Sync + 'static,
    {
        let linearisation = Arc::new(plant.linearisation_at_origin()?);
        Ok(Self {
            inner: Arc::new(plant),
            linearisation,
            regressor: None,
        })
    }

    /// Wraps `plant` with its regressor (`K` parameters), so that `[identification]` can
    /// identify it online.
    ///
    /// # Errors
    /// The linearisation's error.
    pub fn identifiable<P, const K: usize>(plant: P) -> control::Result<Self>
    where
        P: Linearise<N, M> + LinearInParameters<N, M, K> + Clone + Send + Sync + 'static,
    {
        let mut d = Self::new(plant.clone())?;
        d.regressor = Some(Arc::new(super::identify::Erased::<P, K>(plant)));
        Ok(d)
    }

    /// Wraps `plant` with a regressor whose parameter count is known at run time (a plant of
    /// callbacks, [`super::fn_plant_with`]).
    ///
    /// # Errors
    /// The linearisation's error.
    pub(crate) fn with_dyn_regressor<P>(
        plant: P,
        regressor: Arc<dyn super::identify::DynRegressor<N, M>>,
    ) -> control::Result<Self>
    where
        P: Linearise<N, M> + Send + Sync + 'static,
    {
        let mut d = Self::new(plant)?;
        d.regressor = Some(regressor);
        Ok(d)
    }

    /// The number of parameters of the plant's regressor (`None`: not linear in its
    /// parameters, or not wired).
    #[must_use]
    pub fn regressor_len(&self) -> Option<usize> {
        self.regressor.as_ref().map(|r| r.names().len())
    }

    pub(crate) fn regressor(&self) -> Option<&dyn super::identify::DynRegressor<N, M>> {
        self.regressor.as_deref()
    }
}

impl<const N: usize, const M: usize> ControlAffine<N, M> for DynPlant<N, M> {
    fn f(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        self.inner.f(x)
    }
    fn g(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, M> {
        self.inner.g(x)
    }
    fn f_and_g(&self, x: &SVector<f64, N>) -> (SVector<f64, N>, SMatrix<f64, N, M>) {
        self.inner.f_and_g(x)
    }
    fn model_key(&self) -> Option<dynamics::ModelKey> {
        self.inner.model_key()
    }
    fn xdot(&self, x: &SVector<f64, N>, u: &SVector<f64, M>) -> SVector<f64, N> {
        self.inner.xdot(x, u)
    }
    fn g_plus(&self, x: &SVector<f64, N>) -> dynamics::Result<SMatrix<f64, M, N>> {
        self.inner.g_plus(x)
    }
}

impl<const N: usize, const M: usize> Linearise<N, M> for DynPlant<N, M> {
    fn linearisation_at_origin(&self) -> control::Result<(SMatrix<f64, N, N>, SMatrix<f64, N, M>)> {
        Ok(*self.linearisation)
    }
}

macro_rules! built_plant {
    ($($variant:ident => ($n:literal, $m:literal, $d:literal) [$($k:literal),*]),* $(,)?) => {
        /// The sizes `(N states, M inputs)` the experiment layer is compiled for, with the basis
        /// dimension `D = 2N` (`eta = [e; x_r]`). Each size costs one copy of the controller, the
        /// critic and the simulator in the build; the `[q; q̇]` sizes of 1 to 4 joints and the small
        /// single-input systems are enough for the shipped kinds.
        pub const SUPPORTED_SIZES: [(usize, usize); [$($n),*].len()] = [$(($n, $m)),*];

        /// A plant at one of the [`SUPPORTED_SIZES`].
        #[derive(Debug, Clone)]
        pub enum BuiltPlant {
            $(
                #[doc = concat!("`N = ", stringify!($n), "`, `M = ", stringify!($m), "`.")]
                $variant(DynPlant<$n, $m>),
            )*
        }

        impl BuiltPlant {
            /// `(N, M)`.
            #[must_use]
            pub fn size(&self) -> (usize, usize) {
                match self {
                    $(BuiltPlant::$variant(_) => ($n, $m),)*
                }
            }
        }

        $(
            impl SupportedSize for DynPlant<$n, $m> {
                const BASIS_DIM: usize = $d;
                fn into_built(self) -> BuiltPlant {
                    BuiltPlant::$variant(self)
                }
            }
        )*

        impl BuiltPlant {
            /// Calls `visitor` with `plant` and `model` at their common size.
            ///
            /// # Errors
            /// The two sizes when they differ.
            pub fn visit_pair<V: SizeVisitor>(
                plant: BuiltPlant,
                model: BuiltPlant,
                visitor: V,
            ) -> Result<V::Output, ((usize, usize), (usize, usize))> {
                match (plant, model) {
                    $(
                        (BuiltPlant::$variant(p), BuiltPlant::$variant(q)) => {
                            Ok(visitor.visit::<$n, $m, $d>(p, q))
                        }
                    )*
                    (p, q) => Err((p.size(), q.size())),
                }
            }

            /// The regressor sizes (parameter counts) identification is compiled for at each
            /// size: `(N, M, [K, …])`.
            pub const IDENTIFIABLE: [(usize, usize, &'static [usize]); [$($n),*].len()] =
                [$(($n, $m, &[$($k),*])),*];

            /// Calls `visitor` with `plant` and `model` at their common size and the model's
            /// regressor size `K`.
            ///
            /// # Errors
            /// A message: the sizes differ, the model has no regressor, or `K` is not compiled
            /// in at this size.
            pub fn visit_identified<V: IdentifiedVisitor>(
                plant: BuiltPlant,
                model: BuiltPlant,
                visitor: V,
            ) -> Result<V::Output, String> {
                let (size, k) = (model.size(), model.regressor_len());
                let Some(k) = k else {
                    return Err("the model is not linear in its parameters (no regressor): online identification needs dynamics::LinearInParameters".into());
                };
                match (plant, model) {
                    $(
                        (BuiltPlant::$variant(p), BuiltPlant::$variant(q)) => match k {
                            $($k => Ok(visitor.visit::<$n, $m, $d, $k>(p, q)),)*
                            _ => Err(format!(
                                "identification of a model of {k} parameters at {}x{} is not compiled in (this build identifies {:?} parameters at this size; another needs one entry in experiment::plant::spec, built_plant!)",
                                size.0, size.1, [$($k),*] as [usize; [$($k),*].len()]
                            )),
                        },
                    )*
                    (p, q) => Err(format!("plant {:?} and model {:?} differ in size", p.size(), q.size())),
                }
            }

            /// The parameter count of the regressor (`None`: none).
            #[must_use]
            pub fn regressor_len(&self) -> Option<usize> {
                match self {
                    $(BuiltPlant::$variant(p) => p.regressor_len(),)*
                }
            }
        }

        /// A plant of `n` states and `m` inputs from two functions on slices (for a binding
        /// to another language): `f(x)` returns N values, `g(x)` N × M values by rows.
        ///
        /// # Errors
        /// A size this build does not support; the linearisation's error.
        pub fn fn_plant(n: usize, m: usize, f: SliceFn, g: SliceFn) -> Result<BuiltPlant, String> {
            match (n, m) {
                $(($n, $m) => built::<_, $n, $m>(FnPlant::<$n, $m> { f, g }),)*
                _ => Err(unsupported("function", n, m)),
            }
        }

        /// A linear system of `n` states and `m` inputs at its size.
        fn linear_at(spec: &LinearSpec, n: usize, m: usize) -> Result<BuiltPlant, String> {
            match (n, m) {
                $(($n, $m) => {
                    let system = spec.system::<$n, $m>()?;
                    match super::identify::LinearActuated::<$n, $m>::of(&system) {
                        Some(lip) => super::identify::linear_built(lip),
                        None => built::<_, $n, $m>(system),
                    }
                })*
                _ => Err(unsupported("linear", n, m)),
            }
        }
    };
}

// `[K, …]`: the regressor sizes identification is compiled for at that size (pendulum 3,
// planar arm 4 per link, attitude 6, the paper's arm 7, linear M² + M N).
built_plant! {
    S1x1 => (1, 1, 2) [2],
    S2x1 => (2, 1, 4) [3, 4],
    S3x1 => (3, 1, 6) [4],
    S4x1 => (4, 1, 8) [5],
    S4x2 => (4, 2, 8) [7, 8, 12],
    S6x3 => (6, 3, 12) [6, 12, 27],
    S8x4 => (8, 4, 16) [16, 48],
}

/// What runs at one size with identification: [`BuiltPlant::visit_identified`] calls
/// [`visit`](IdentifiedVisitor::visit) with the constants of the size and the model's
/// regressor size `K`.
pub trait IdentifiedVisitor {
    /// What the visit returns.
    type Output;
    /// The work at size `(N, M)` with `K` parameters.
    fn visit<const N: usize, const M: usize, const D: usize, const K: usize>(
        self,
        plant: DynPlant<N, M>,
        model: DynPlant<N, M>,
    ) -> Self::Output;
}

/// What runs at one size: [`BuiltPlant::visit_pair`] calls [`visit`](SizeVisitor::visit) with
/// the constants of the plant's size (`D = 2N`, the basis dimension).
pub trait SizeVisitor {
    /// What the visit returns.
    type Output;
    /// The work at size `(N, M)`.
    fn visit<const N: usize, const M: usize, const D: usize>(
        self,
        plant: DynPlant<N, M>,
        model: DynPlant<N, M>,
    ) -> Self::Output;
}

/// A [`DynPlant`] of a size the experiment layer is compiled for ([`SUPPORTED_SIZES`]); a
/// plant of another size does not compile into a [`BuiltPlant`].
pub trait SupportedSize: Sized {
    /// The basis dimension `2N`.
    const BASIS_DIM: usize;
    /// The plant as a [`BuiltPlant`].
    fn into_built(self) -> BuiltPlant;
}

/// Wraps `plant` of size `(N, M)` into a [`BuiltPlant`] (what [`PlantSpec::build`] returns).
///
/// # Errors
/// The linearisation's error, as a message.
pub fn built<P, const N: usize, const M: usize>(plant: P) -> Result<BuiltPlant, String>
where
    P: Linearise<N, M> + Send + Sync + 'static,
    DynPlant<N, M>: SupportedSize,
{
    DynPlant::new(plant)
        .map(SupportedSize::into_built)
        .map_err(|e| format!("linearisation at the origin: {e}"))
}

/// [`built`] for a plant linear in its `K` parameters: the built plant carries its regressor,
/// so that `[identification]` identifies it.
///
/// # Errors
/// The linearisation's error, as a message.
pub fn built_identifiable<P, const N: usize, const M: usize, const K: usize>(
    plant: P,
) -> Result<BuiltPlant, String>
where
    P: Linearise<N, M> + LinearInParameters<N, M, K> + Clone + Send + Sync + 'static,
    DynPlant<N, M>: SupportedSize,
{
    DynPlant::identifiable::<P, K>(plant)
        .map(SupportedSize::into_built)
        .map_err(|e| format!("linearisation at the origin: {e}"))
}

fn unsupported(kind: &str, n: usize, m: usize) -> String {
    let sizes: Vec<String> = SUPPORTED_SIZES
        .iter()
        .map(|(n, m)| format!("{n}x{m}"))
        .collect();
    format!(
        "a {kind} plant with {n} states and {m} inputs: this build runs the sizes (states x inputs) {}; another size needs one line in experiment::plant::spec (built_plant!)",
        sizes.join(", ")
    )
}

/// A function of the state as a slice, returning a vector (see [`fn_plant`]).
pub type SliceFn = Arc<dyn Fn(&[f64]) -> Vec<f64> + Send + Sync>;

/// A plant given by two functions on slices; a result of the wrong length is NaN (the
/// simulator reports it as a non-finite state, with its time).
struct FnPlant<const N: usize, const M: usize> {
    f: SliceFn,
    g: SliceFn,
}

impl<const N: usize, const M: usize> ControlAffine<N, M> for FnPlant<N, M> {
    fn f(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        let v = (self.f)(x.as_slice());
        SVector::from_fn(|i, _| if v.len() == N { v[i] } else { f64::NAN })
    }
    fn g(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, M> {
        let v = (self.g)(x.as_slice());
        SMatrix::from_fn(|i, j| {
            if v.len() == N * M {
                v[i * M + j]
            } else {
                f64::NAN
            }
        })
    }
}

impl<const N: usize, const M: usize> Linearise<N, M> for FnPlant<N, M> {}

/// `kind = "manipulator2"`: the paper's 2-link arm (SPEC §3), its seven parameters `p1 p2 p3
/// fd1 fd2 fs1 fs2`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(transparent)]
pub struct Manipulator2(pub ManipulatorParams);

impl PlantSpec for Manipulator2 {
    fn kind(&self) -> &'static str {
        "manipulator2"
    }
    fn parameter_names(&self) -> Vec<String> {
        dynamics::MANIPULATOR_PARAMETER_NAMES
            .iter()
            .map(|s| (*s).to_string())
            .collect()
    }
    fn parameters(&self) -> Vec<f64> {
        self.0.to_vector().as_slice().to_vec()
    }
    fn with_parameters(&self, values: &[f64]) -> Result<Box<dyn PlantSpec>, String> {
        let v: [f64; 7] = values
            .try_into()
            .map_err(|_| format!("expected 7 parameters, got {}", values.len()))?;
        let p = ManipulatorParams::from_vector(&SVector::from(v));
        p.validate().map_err(|e| e.to_string())?;
        Ok(Box::new(Manipulator2(p)))
    }
    fn build(&self) -> Result<BuiltPlant, String> {
        let limit = crate::limits::MAX_PLANT_PARAMETER;
        for (name, v) in self.parameter_names().iter().zip(self.parameters()) {
            if v.is_finite() && v.abs() > limit {
                return Err(format!("{name} = {v:?} is beyond the limit {limit:e}"));
            }
        }
        let arm = self.0.validate().map_err(|e| e.to_string())?;
        built_identifiable::<_, 4, 2, 7>(arm)
    }
    fn to_table(&self) -> toml::Table {
        let mut t = toml::Table::try_from(self.0).unwrap_or_default();
        t.insert("kind".into(), "manipulator2".into());
        t
    }
    fn clone_box(&self) -> Box<dyn PlantSpec> {
        Box::new(*self)
    }
}

/// `kind = "linear"`: `xdot = A x + B u`, `A` and `B` given by rows; parameters `A.i.j`,
/// `B.i.j` (1-based).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearSpec {
    /// `A`, N rows of N entries (1/s).
    #[serde(rename = "A")]
    pub a: Vec<Vec<f64>>,
    /// `B`, N rows of M entries.
    #[serde(rename = "B")]
    pub b: Vec<Vec<f64>>,
}

impl LinearSpec {
    /// `(N, M)`, checking that the rows are of equal length and `B` has N rows.
    fn size(&self) -> Result<(usize, usize), String> {
        let n = self.a.len();
        if n == 0 {
            return Err("A has no rows".into());
        }
        if let Some(i) = self.a.iter().position(|r| r.len() != n) {
            return Err(format!(
                "A is {n} rows: row {} has {} entries, expected {n} (A is square)",
                i + 1,
                self.a[i].len()
            ));
        }
        if self.b.len() != n {
            return Err(format!(
                "B has {} rows, expected {n} (one per state)",
                self.b.len()
            ));
        }
        let m = self.b[0].len();
        if m == 0 {
            return Err("B has no columns".into());
        }
        if let Some(i) = self.b.iter().position(|r| r.len() != m) {
            return Err(format!(
                "B row {} has {} entries, row 1 has {m}",
                i + 1,
                self.b[i].len()
            ));
        }
        Ok((n, m))
    }

    fn system<const N: usize, const M: usize>(&self) -> Result<LinearSystem<N, M>, String> {
        let a = SMatrix::<f64, N, N>::from_fn(|i, j| self.a[i][j]);
        let b = SMatrix::<f64, N, M>::from_fn(|i, j| self.b[i][j]);
        LinearSystem::new(a, b).map_err(|e| e.to_string())
    }
}

impl PlantSpec for LinearSpec {
    fn kind(&self) -> &'static str {
        "linear"
    }
    fn parameter_names(&self) -> Vec<String> {
        let mut names = Vec::new();
        for (m, rows) in [("A", &self.a), ("B", &self.b)] {
            for (i, row) in rows.iter().enumerate() {
                for j in 0..row.len() {
                    names.push(format!("{m}.{}.{}", i + 1, j + 1));
                }
            }
        }
        names
    }
    fn parameters(&self) -> Vec<f64> {
        self.a.iter().chain(&self.b).flatten().copied().collect()
    }
    fn with_parameters(&self, values: &[f64]) -> Result<Box<dyn PlantSpec>, String> {
        let count = self.parameters().len();
        if values.len() != count {
            return Err(format!("expected {count} parameters, got {}", values.len()));
        }
        let mut it = values.iter().copied();
        let mut fill = |rows: &[Vec<f64>]| -> Vec<Vec<f64>> {
            rows.iter()
                .map(|r| r.iter().map(|_| it.next().unwrap_or(f64::NAN)).collect())
                .collect()
        };
        let (a, b) = (fill(&self.a), fill(&self.b));
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return Err(format!(
                "{} = {:?} is not finite",
                self.parameter_names()[k],
                values[k]
            ));
        }
        Ok(Box::new(LinearSpec { a, b }))
    }
    fn build(&self) -> Result<BuiltPlant, String> {
        let (n, m) = self.size()?;
        let names = self.parameter_names();
        if let Some(k) = self.parameters().iter().position(|v| !v.is_finite()) {
            return Err(format!("{} is not finite", names[k]));
        }
        linear_at(self, n, m)
    }
    fn to_table(&self) -> toml::Table {
        let mut t = toml::Table::try_from(self).unwrap_or_default();
        t.insert("kind".into(), "linear".into());
        t
    }
    /// `[q; q̇]` when `A = [[0, I], [*, *]]` and `B = [0; *]` with `N = 2M` (exactly: the
    /// structure is written, not computed).
    #[allow(clippy::float_cmp)]
    fn second_order(&self) -> bool {
        let Ok((n, m)) = self.size() else {
            return false;
        };
        if n != 2 * m {
            return false;
        }
        (0..m).all(|i| {
            (0..n).all(|j| self.a[i][j] == if j == m + i { 1.0 } else { 0.0 })
                && self.b[i].iter().all(|v| *v == 0.0)
        })
    }
    fn clone_box(&self) -> Box<dyn PlantSpec> {
        Box::new(self.clone())
    }
}
