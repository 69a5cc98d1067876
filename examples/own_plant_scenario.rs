//! Your own Rust plant in scenario files: a Duffing oscillator `m q̈ = u − c q̇ − k q − a q³`
//! registered as `kind = "duffing"` in one line, then read from a scenario file, run, and
//! swept by Monte Carlo over its own parameter names (the model stays nominal).
//! `cargo run --release --example own_plant_scenario`.

use control::Linearise;
use dynamics::ControlAffine;
use experiment::plant::{built, BuiltPlant, PlantScenario, PlantSpec};
use nalgebra::{matrix, vector, SMatrix, SVector};

/// The plant and its `[plant]` table: `x = [q, q̇]` (m, m/s), `u` a force (N).
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Duffing {
    mass: f64,
    damping: f64,
    stiffness: f64,
    cubic: f64,
}

impl ControlAffine<2, 1> for Duffing {
    fn f(&self, x: &SVector<f64, 2>) -> SVector<f64, 2> {
        let spring = self.stiffness * x[0] + self.cubic * x[0].powi(3);
        vector![x[1], -(spring + self.damping * x[1]) / self.mass]
    }
    fn g(&self, _x: &SVector<f64, 2>) -> SMatrix<f64, 2, 1> {
        matrix![0.0; 1.0 / self.mass]
    }
}

// The LQR start linearises the plant at the origin (central differences).
impl Linearise<2, 1> for Duffing {}

/// What scenario files, `run`, `sweep` and Monte Carlo need: the parameters by name.
impl PlantSpec for Duffing {
    fn kind(&self) -> &'static str {
        "duffing"
    }
    fn parameter_names(&self) -> Vec<String> {
        ["mass", "damping", "stiffness", "cubic"].map(String::from).to_vec()
    }
    fn parameters(&self) -> Vec<f64> {
        vec![self.mass, self.damping, self.stiffness, self.cubic]
    }
    fn with_parameters(&self, v: &[f64]) -> Result<Box<dyn PlantSpec>, String> {
        let [mass, damping, stiffness, cubic] = v.try_into().map_err(|_| "4 parameters")?;
        let d = Duffing { mass, damping, stiffness, cubic };
        d.build()?;
        Ok(Box::new(d))
    }
    fn build(&self) -> Result<BuiltPlant, String> {
        if !(self.mass.is_finite() && self.mass > 0.0) {
            return Err(format!("mass must be finite and > 0, got {:?}", self.mass));
        }
        built::<_, 2, 1>(*self)
    }
    fn to_table(&self) -> toml::Table {
        let mut t = toml::Table::try_from(self).unwrap_or_default();
        t.insert("kind".into(), "duffing".into());
        t
    }
    fn clone_box(&self) -> Box<dyn PlantSpec> {
        Box::new(*self)
    }
}

const SCENARIO: &str = r#"
name = "duffing"
[plant]
kind = "duffing"
mass = 1.0
damping = 0.4
stiffness = 1.0
cubic = 0.5

[reference]
kind = "sines"
amplitude = [0.5]
omega = [1.0]

[run]
x0 = [0.2, 0.0]
horizon = 10.0

[controller]
r = [1.0]
initial_weights = { lqr = { q = [10.0, 1.0] } }
law = { k_c = 1.0, k_e = 0.1 }

[controller.buffer]
capacity = 10
recorder = { sv_max = { eps_new = 0.1 } }
replay = "reevaluated"
record_period = 0.01

[controller.cost]
kind = "prescribed"
rho = [{ kind = "exponential", rho_0 = 1.0, rho_inf = 0.05, l = 0.5 }, { kind = "exponential", rho_0 = 1.0, rho_inf = 0.05, l = 0.5 }]
alpha = [0.6, 1.5]
k = [1.0, 0.1]
h = [0.01, 0.01]
beta = [10.0, 10.0]
reference_ppf = "none"

[monte_carlo]
mass = 0.2
cubic = 0.5
"#;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // The one line: from here on `[plant] kind = "duffing"` works in scenario files.
    experiment::plant::register::<Duffing>("duffing")?;

    let scenario = PlantScenario::load_str(SCENARIO, "duffing.toml")?;
    let nominal = experiment::plant::simulate(&scenario, |_: f64| {})?;
    let m = &nominal.run.metrics;
    println!(
        "nominal: {} , max funnel ratio {:?}, cost {:?}",
        m.status, m.max_funnel_ratio, m.cost_integral
    );
    // Four Monte Carlo draws of the true plant's `mass` and `cubic` (±20 %, ±50 %).
    let mut kept = 0;
    for run in experiment::plant::plan(SCENARIO, "duffing.toml", &[], Some(4), 1)? {
        let r = experiment::plant::simulate(&run.scenario, |_: f64| {})?;
        let keeps =
            r.run.metrics.status.is_completed() && r.run.metrics.first_violation_time_s.is_none();
        kept += usize::from(keeps);
        println!("draw {}: {:?} -> {}", run.index + 1, run.drawn, r.run.metrics.status);
    }
    println!("kept the funnel in {kept} of 4 draws");
    prescribed_examples::finish("own_plant_scenario", &nominal.run)
}
