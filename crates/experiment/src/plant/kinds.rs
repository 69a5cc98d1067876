//! The `dynamics` kinds as scenario kinds: `pendulum`, `planar_arm` (1 to 4 links here) and
//! `attitude`, their parameters named by `dynamics::NamedParameters` (one list, in dynamics).

use control::Linearise;
use dynamics::{
    AttitudeParams, ControlAffine, LinearInParameters, NamedParameters, PendulumParams,
    PlanarArmParams,
};
use nalgebra::{SMatrix, SVector};

use super::spec::{built_identifiable, BuiltPlant, PlantSpec, SupportedSize};

/// A `dynamics` plant linearised at the origin by central differences (the LQR start's
/// linearisation; `control::Linearise` cannot be implemented here for a `dynamics` type).
#[derive(Clone)]
struct CentralDifference<P>(P);

impl<P: ControlAffine<N, M>, const N: usize, const M: usize> ControlAffine<N, M>
    for CentralDifference<P>
{
    fn f(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        self.0.f(x)
    }
    fn g(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, M> {
        self.0.g(x)
    }
    fn f_and_g(&self, x: &SVector<f64, N>) -> (SVector<f64, N>, SMatrix<f64, N, M>) {
        self.0.f_and_g(x)
    }
    fn model_key(&self) -> Option<dynamics::ModelKey> {
        self.0.model_key()
    }
    fn xdot(&self, x: &SVector<f64, N>, u: &SVector<f64, M>) -> SVector<f64, N> {
        self.0.xdot(x, u)
    }
    fn g_plus(&self, x: &SVector<f64, N>) -> dynamics::Result<SMatrix<f64, M, N>> {
        self.0.g_plus(x)
    }
}

impl<P: ControlAffine<N, M>, const N: usize, const M: usize> Linearise<N, M>
    for CentralDifference<P>
{
}

impl<P, const N: usize, const M: usize, const K: usize> LinearInParameters<N, M, K>
    for CentralDifference<P>
where
    P: LinearInParameters<N, M, K>,
{
    fn parameter_names(&self) -> [&'static str; K] {
        self.0.parameter_names()
    }
    fn parameters(&self) -> SVector<f64, K> {
        self.0.parameters()
    }
    fn with_parameters(&self, theta: &SVector<f64, K>) -> dynamics::Result<Self> {
        self.0.with_parameters(theta).map(CentralDifference)
    }
    fn regressor_a(&self, x: &SVector<f64, N>) -> SMatrix<f64, M, K> {
        self.0.regressor_a(x)
    }
    fn regressor_b(&self, x: &SVector<f64, N>) -> SMatrix<f64, M, K> {
        self.0.regressor_b(x)
    }
    fn project_physical(&self, theta: &mut SVector<f64, K>, margin: f64) -> bool {
        self.0.project_physical(theta, margin)
    }
}

/// `p` behind a pointer with its regressor of `K` parameters.
fn wrap<P, const N: usize, const M: usize, const K: usize>(p: P) -> Result<BuiltPlant, String>
where
    P: ControlAffine<N, M> + LinearInParameters<N, M, K> + Clone + Send + Sync + 'static,
    super::spec::DynPlant<N, M>: SupportedSize,
{
    built_identifiable::<_, N, M, K>(CentralDifference(p))
}

fn table_of<T: serde::Serialize>(value: &T, kind: &str) -> toml::Table {
    let mut t = toml::Table::try_from(value).unwrap_or_default();
    t.insert("kind".into(), kind.into());
    t
}

macro_rules! named_kind {
    ($name:ident, $params:ty, $kind:literal, $second_order:expr, |$p:ident| $build:expr) => {
        #[doc = concat!("`kind = \"", $kind, "\"`: [`dynamics::", stringify!($params), "`].")]
        #[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
        #[serde(transparent)]
        pub struct $name(pub $params);

        impl PlantSpec for $name {
            fn kind(&self) -> &'static str {
                $kind
            }
            fn parameter_names(&self) -> Vec<String> {
                self.0.parameter_names()
            }
            fn parameters(&self) -> Vec<f64> {
                self.0.parameter_values()
            }
            fn with_parameters(&self, values: &[f64]) -> Result<Box<dyn PlantSpec>, String> {
                let p = self
                    .0
                    .with_parameter_values(values)
                    .map_err(|e| e.to_string())?;
                let spec = $name(p);
                spec.build()?;
                Ok(Box::new(spec))
            }
            fn build(&self) -> Result<BuiltPlant, String> {
                let $p = &self.0;
                $build
            }
            fn to_table(&self) -> toml::Table {
                table_of(&self.0, $kind)
            }
            fn second_order(&self) -> bool {
                $second_order
            }
            fn clone_box(&self) -> Box<dyn PlantSpec> {
                Box::new(self.clone())
            }
        }
    };
}

named_kind!(PendulumKind, PendulumParams, "pendulum", true, |p| {
    wrap::<_, 2, 1, 3>(p.validate().map_err(|e| e.to_string())?)
});

named_kind!(AttitudeKind, AttitudeParams, "attitude", false, |p| {
    wrap::<_, 6, 3, 6>(p.validate().map_err(|e| e.to_string())?)
});

/// The number of links this build runs for `planar_arm` (its sizes are among
/// [`super::SUPPORTED_SIZES`]).
pub const PLANAR_ARM_LINKS: std::ops::RangeInclusive<usize> = 1..=4;

named_kind!(PlanarArmKind, PlanarArmParams, "planar_arm", true, |p| {
    let e = |e: dynamics::Error| e.to_string();
    match p.links.len() {
        1 => wrap::<_, 2, 1, 4>(p.validate::<2, 1>().map_err(e)?),
        2 => wrap::<_, 4, 2, 8>(p.validate::<4, 2>().map_err(e)?),
        3 => wrap::<_, 6, 3, 12>(p.validate::<6, 3>().map_err(e)?),
        4 => wrap::<_, 8, 4, 16>(p.validate::<8, 4>().map_err(e)?),
        n => Err(format!(
            "a planar arm of {n} links: this build runs {} to {} links (the sizes of experiment::plant::SUPPORTED_SIZES)",
            PLANAR_ARM_LINKS.start(),
            PLANAR_ARM_LINKS.end()
        )),
    }
});
