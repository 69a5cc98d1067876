//! Any plant, every layer (SPEC §16): scenario files whose `[plant]` and `[model]` name a
//! `kind`, run and swept (Monte Carlo by parameter name, the model kept nominal) for a plant of
//! any kind and any supported size.
//!
//! - A **kind** is a [`PlantSpec`]: it names its parameters once
//!   ([`PlantSpec::parameter_names`]), gives and replaces their values, and builds the plant.
//!   Built in: `manipulator2` (the paper's arm), `linear` (`A`, `B`), and the `dynamics` kinds
//!   `pendulum`, `planar_arm` (1 to 4 links) and `attitude`; a user's Rust plant is one
//!   [`register`] call away.
//! - A **size** `(N, M)` is what the controller, critic and simulator are compiled for
//!   ([`SUPPORTED_SIZES`]): the plant is behind a pointer ([`DynPlant`]), so every kind of one
//!   size shares one copy of the loop, and [`BuiltPlant::visit_pair`] is the one point that
//!   turns the run-time size into the constants.
//! - A **plant scenario** ([`PlantScenarioFile`], checked into a [`PlantScenario`]) is a
//!   scenario file with a `kind`; [`run_plant_scenario`] runs it as `cargo xtask run` does,
//!   [`sweep`] as `cargo xtask sweep` does, and [`run_plant`] runs its settings on a plant
//!   given in code.
//!
//! - A **plant of functions** ([`fn_plant_with`], for a binding to another language: the
//!   Python package's `Plant(f, g, …)`) is built at its size from slice functions of
//!   `(x, θ)`, optionally with a regressor (identified online, its estimate kept in a box)
//!   and an analytic linearisation at the origin.
//!
//! A file whose `[plant]` has no `kind` is the arm's own schema ([`crate::scenario`]), which
//! keeps everything the paper's suites use (PPC, identification, the paper's ranking cost);
//! [`has_plant_kind`] tells the two apart.
//!
//! ```
//! use experiment::plant::{simulate, PlantScenario, PlantSpec};
//!
//! // The shipped mass-spring-damper (`[plant] kind = "linear"`), on a 1 s horizon.
//! let text = experiment::scenario::builtin("linear").expect("shipped");
//! let text = experiment::scenario::apply_sets(text, "linear.toml", &["run.horizon=1.0".into()])?;
//! let s = PlantScenario::load_str(&text, "linear.toml")?;
//! assert_eq!(s.plant.parameter_names()[2], "A.2.1");
//! let run = simulate(&s, |_: f64| {})?;
//! assert!(run.record.completed());
//! # Ok::<(), anyhow::Error>(())
//! ```

/// The shipped scenarios of plants other than the paper's arm (SPEC §16), embedded as the
/// suites' are: `(name, file text)`. Each keeps its funnel over its horizon.
pub const BUILTIN_PLANT_SCENARIOS: [(&str, &str); 4] = [
    ("linear", include_str!("../../../scenarios/linear.toml")),
    ("pendulum", include_str!("../../../scenarios/pendulum.toml")),
    ("attitude", include_str!("../../../scenarios/attitude.toml")),
    ("arm3", include_str!("../../../scenarios/arm3.toml")),
];

#[doc(hidden)]
pub mod callbacks;
#[doc(hidden)]
pub mod file;
#[doc(hidden)]
pub mod identify;
#[doc(hidden)]
pub mod kinds;
pub mod optimum;
#[doc(hidden)]
pub mod run;
#[doc(hidden)]
pub mod spec;
pub mod suite;
#[doc(hidden)]
pub mod sweep;

pub use callbacks::{fn_plant_with, FnIdentification, FnLinearisation, FnPlantSpec, SliceDynamics};
pub use file::{
    has_plant_kind, AnyBasisSpec, AnyPolicySpec, AnyReferenceSpec, AnyRunSpec, MonteCarlo,
    OneOrMany, PlantScenario, PlantScenarioFile,
};
pub use identify::LinearActuated;
pub use kinds::{AttitudeKind, PendulumKind, PlanarArmKind, PLANAR_ARM_LINKS};
pub use run::{
    basis, reference, run_built, run_plant, run_plant_scenario, simulate, AnyReference,
    PlantIdentification, PlantRun, Problem,
};
pub use spec::{
    built, built_identifiable, fn_plant, read_table, register, BuiltPlant, DynPlant,
    IdentifiedVisitor, LinearSpec, Manipulator2, PlantSpec, SizeVisitor, SliceFn, SupportedSize,
    BUILTIN_KINDS, SUPPORTED_SIZES,
};
pub use sweep::{drawn_names, perturb, plan, run_one, sweep, PlannedPlantRun};
