//! Controller settings (serde, validated once into [`ValidSettings`]).
//!
//! The named constructors are the paper's experiments (SPEC §6) and the working configurations
//! of SPEC §10 for its 4-state, 2-input manipulator: [`ControllerSettings::paper_otcp`],
//! [`ControllerSettings::paper_pp`], [`ControllerSettings::otcp`], [`ControllerSettings::pp`].
//! There is no `Default`: every setting depends on the plant (its sizes, its funnel), and the
//! paper's are asked for by name; [`ControllerSettings::prescribed`] is the starting point for
//! another plant.

use std::f64::consts::PI;

use critic::{BufferSettings, LawSettings};
use nalgebra::SMatrix;
use ppf::{BarrierPenalty, Funnel, PpfSpec};
use serde::{Deserialize, Serialize};

use crate::cost::RunningCost;
use crate::error::{check_len, invalid, Field, Result};

/// `rho_0 = 60π/180` of the paper's PPF (rad).
pub const PAPER_RHO_0: f64 = 60.0 * PI / 180.0;
/// `rho_inf = 3π/180` of the paper's PPF (rad).
pub const PAPER_RHO_INF: f64 = 3.0 * PI / 180.0;
/// Decay rate `l = 0.1` of the paper's PPF (1/s).
pub const PAPER_L: f64 = 0.1;

/// Everything a [`crate::Controller`] needs besides the plant, reference and basis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSettings {
    /// The running cost's state part.
    pub cost: CostSettings,
    /// Diagonal of the input weight `R` (M entries, each > 0).
    pub r: Vec<f64>,
    /// Update law (gains `k_c`, `k_e`, `Gamma`, normalisation).
    pub law: LawSettings,
    /// Experience buffer (capacity, recorder, replay reading, and the recorder period
    /// `buffer.record_period` (s): the current point is offered every `record_period`, paper
    /// 0.01 s).
    pub buffer: BufferSettings,
    /// Initial critic weights `W0`.
    pub initial_weights: InitialWeights,
}

/// State part of the running cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CostSettings {
    /// `eᵀ Q e` with `Q = diag(q)` (N entries, each >= 0).
    Quadratic {
        /// Diagonal of `Q`.
        q: Vec<f64>,
    },
    /// The barrier penalty `P(eta, t)` of SPEC §2.
    Prescribed(PrescribedSettings),
}

/// Parameters of the prescribed-performance cost (SPEC §2, §6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrescribedSettings {
    /// Error PPFs `rho_i` (N), in the unit of `e_i`.
    pub rho: Vec<PpfSpec>,
    /// Funnel widths `alpha_i > 0` (N): `|e_i| < alpha_i rho_i(t)`.
    pub alpha: Vec<f64>,
    /// Error barrier weights `k_i >= 0` (N).
    pub k: Vec<f64>,
    /// Reference barrier weights `h_i >= 0` (N).
    pub h: Vec<f64>,
    /// Reference barrier widths `beta_i > 0` (N): `|x_ri| < beta_i rho_ri(t)`.
    pub beta: Vec<f64>,
    /// The reference barrier's PPF `rho_r` (\[R2\]).
    pub reference_ppf: ReferencePpf,
}

/// The PPF of the reference barrier (\[R2\]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReferencePpf {
    /// `rho_r = rho` (the paper's choice; infeasible for the paper's experiment).
    SameAsError,
    /// Its own PPFs (N), e.g. constant `rho_0` (the loose barrier of SPEC §10).
    Own(Vec<PpfSpec>),
    /// No reference barrier: the cost is the error barrier alone (`beta` and `h` are unused,
    /// and the pre-flight checks no reference bound).
    None,
}

/// Initial critic weights `W0`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialWeights {
    /// `W0 = 0` (the paper; the initial policy is then `u = nu`).
    Zero,
    /// The projected LQR value of SPEC §10 \[R7\], with `Q = diag(q)` (N) and the cost's `R`.
    Lqr {
        /// Diagonal of the LQR state weight.
        q: Vec<f64>,
    },
    /// The LQR start designed for the running cost itself: the projected LQR value (as
    /// [`InitialWeights::Lqr`]) with `Q` the quadratic approximation of the state cost at
    /// `e = 0` and `t = design_time` ([`crate::RunningCost::quadratic_approximation`]): for the
    /// prescribed-performance cost `Q = diag(k_i / (alpha_i rho_i(t))²)`, for a quadratic cost
    /// its own `Q`.
    LqrPp {
        /// Time (s) whose funnel width `rho(t)` the design uses; 0 = the start of the run.
        #[serde(default)]
        design_time: f64,
    },
    /// Explicit weights (one per basis feature).
    Given(Vec<f64>),
}

fn paper_ppf() -> PpfSpec {
    PpfSpec::Exponential {
        rho_0: PAPER_RHO_0,
        rho_inf: PAPER_RHO_INF,
        l: PAPER_L,
    }
}

fn paper_law() -> LawSettings {
    LawSettings {
        k_c: 100.0,
        k_e: 10.0,
        ..LawSettings::default()
    }
}

fn paper_buffer() -> BufferSettings {
    BufferSettings {
        capacity: 25,
        recorder: critic::RecorderKind::SvMax { eps_new: 0.1 },
        replay: critic::Replay::Frozen,
        record_period: 0.01,
        ..BufferSettings::default()
    }
}

impl ControllerSettings {
    /// Paper §6, OTCP: `Q = 8 I₄`, `R = I₂`, `k_c = 100`, `k_e = 10`, `Gamma = I`, `P = 25`,
    /// SV-max recorder, `Frozen` replay, `W0 = 0`, record period 10 ms (`buffer.record_period`).
    #[must_use]
    pub fn paper_otcp() -> Self {
        Self {
            cost: CostSettings::Quadratic { q: vec![8.0; 4] },
            r: vec![1.0; 2],
            law: paper_law(),
            buffer: paper_buffer(),
            initial_weights: InitialWeights::Zero,
        }
    }

    /// Paper §6, PP-OTCP, literally: `rho_i = (60π/180 − 3π/180) e^{−0.1t} + 3π/180`,
    /// `alpha = [0.2, 0.25, 0.25, 0.25]`, `k = [1, 0.3, 1, 1]`, `h = 0.01`, `beta = 10`,
    /// `rho_r = rho`; `k_c = 100`, `k_e = 10`, `Frozen`, SV-max, `W0 = 0`.
    #[must_use]
    pub fn paper_pp() -> Self {
        Self {
            cost: CostSettings::Prescribed(PrescribedSettings::paper()),
            ..Self::paper_otcp()
        }
    }

    /// SPEC §10 `otcp`: [`paper_otcp`](Self::paper_otcp) with `Reevaluated` replay and the
    /// projected LQR `W0` (`Q = 8 I₄`).
    #[must_use]
    pub fn otcp() -> Self {
        let mut s = Self::paper_otcp();
        s.buffer.replay = critic::Replay::Reevaluated;
        s.initial_weights = InitialWeights::Lqr { q: vec![8.0; 4] };
        s
    }

    /// SPEC §10 `pp`: [`paper_pp`](Self::paper_pp) with `Reevaluated` replay, projected LQR
    /// `W0` (`Q = 8 I₄`), `k_c = 10`, `k_e = 1`, and the reference barrier on the constant
    /// PPF `rho_r = rho_0` (\[R2\]).
    #[must_use]
    pub fn pp() -> Self {
        let mut s = Self::paper_pp();
        s.buffer.replay = critic::Replay::Reevaluated;
        s.initial_weights = InitialWeights::Lqr { q: vec![8.0; 4] };
        s.law.k_c = 10.0;
        s.law.k_e = 1.0;
        if let CostSettings::Prescribed(p) = &mut s.cost {
            p.reference_ppf = ReferencePpf::Own(vec![PpfSpec::Constant { rho: PAPER_RHO_0 }; 4]);
        }
        s
    }

    /// A prescribed-performance controller for any plant, with the working defaults of
    /// SPEC §10's `pp` where they do not depend on the robot: the gains `k_c = 10`, `k_e = 1`,
    /// `Reevaluated` replay, the SV-max buffer of 25 points recorded every 10 ms, and the LQR
    /// start designed for this cost at `t = 0` ([`InitialWeights::LqrPp`]). `r` is the diagonal
    /// of `R` (one entry per input). Change a field afterwards to depart from a default; the
    /// sizes are checked against the plant when the controller is built.
    #[must_use]
    pub fn prescribed(cost: PrescribedSettings, r: Vec<f64>) -> Self {
        let mut buffer = paper_buffer();
        buffer.replay = critic::Replay::Reevaluated;
        Self {
            cost: CostSettings::Prescribed(cost),
            r,
            law: LawSettings {
                k_c: 10.0,
                k_e: 1.0,
                ..paper_law()
            },
            buffer,
            initial_weights: InitialWeights::LqrPp { design_time: 0.0 },
        }
    }

    /// Checks the settings against the sizes `N` (states) and `M` (inputs) and builds the
    /// running cost. The law and buffer settings are validated by the critic.
    ///
    /// # Errors
    /// [`crate::Error::DimensionMismatch`] for a vector of the wrong length;
    /// [`crate::Error::InvalidSetting`] / [`crate::Error::Ppf`] for a value out of its domain.
    pub fn validate<const N: usize, const M: usize>(&self) -> Result<ValidSettings<N, M>> {
        check_len((Field::key("r"), "r (diagonal of R)"), M, self.r.len())?;
        let mut r = SMatrix::<f64, M, M>::zeros();
        for (i0, &v) in self.r.iter().enumerate() {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(
                    Field::entry("r", i0 + 1),
                    v,
                    "must be finite and > 0",
                ));
            }
            r[(i0, i0)] = v;
        }
        let period = self.buffer.record_period;
        if !(period.is_finite() && period > 0.0) {
            return Err(invalid(
                "buffer.record_period",
                period,
                "must be finite and > 0 (s)",
            ));
        }
        let start = self.buffer.record_start;
        if !(start.is_finite() && start >= 0.0) {
            return Err(invalid(
                "buffer.record_start",
                start,
                "must be finite and >= 0 (s)",
            ));
        }
        let cost = self.cost.build::<N, M>(r)?;
        if let InitialWeights::Lqr { q } = &self.initial_weights {
            check_len("initial_weights.lqr.q", N, q.len())?;
            check_diag_nonneg("initial_weights.lqr.q", q)?;
        }
        if let InitialWeights::LqrPp { design_time } = &self.initial_weights {
            if !(design_time.is_finite() && *design_time >= 0.0) {
                return Err(invalid(
                    "initial_weights.lqr_pp.design_time",
                    *design_time,
                    "must be finite and >= 0 (s)",
                ));
            }
        }
        if let InitialWeights::Given(w) = &self.initial_weights {
            if let Some((i0, v)) = w.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(invalid(
                    Field::entry("initial_weights.given", i0 + 1),
                    *v,
                    "must be finite",
                ));
            }
        }
        Ok(ValidSettings {
            settings: self.clone(),
            cost,
            r,
        })
    }
}

fn check_diag_nonneg(name: &'static str, q: &[f64]) -> Result<()> {
    for (i0, &v) in q.iter().enumerate() {
        if !(v.is_finite() && v >= 0.0) {
            return Err(invalid(
                Field::entry(name, i0 + 1),
                v,
                "must be finite and >= 0",
            ));
        }
    }
    Ok(())
}

fn to_array<const N: usize>(what: &'static str, v: &[f64]) -> Result<[f64; N]> {
    check_len(what, N, v.len())?;
    let mut a = [0.0; N];
    a.copy_from_slice(v);
    Ok(a)
}

fn build_ppfs<const N: usize>(what: &'static str, specs: &[PpfSpec]) -> Result<[ppf::AnyPpf; N]> {
    check_len(what, N, specs.len())?;
    let mut out = Vec::with_capacity(N);
    for s in specs {
        out.push(s.build()?);
    }
    out.try_into()
        .map_err(|v: Vec<ppf::AnyPpf>| crate::Error::DimensionMismatch {
            what: what.into(),
            field: Some(Field::key(what)),
            expected: N,
            got: v.len(),
        })
}

impl PrescribedSettings {
    /// The error barrier alone: `|e_i| < alpha_i rho_i(t)` with weights `k_i` (one entry of
    /// each per state), and no reference barrier ([`ReferencePpf::None`]; its `h` and `beta`
    /// are then not read and left empty). Checked when the controller is built.
    #[must_use]
    pub fn funnel(rho: Vec<PpfSpec>, alpha: Vec<f64>, k: Vec<f64>) -> Self {
        Self {
            rho,
            alpha,
            k,
            h: Vec::new(),
            beta: Vec::new(),
            reference_ppf: ReferencePpf::None,
        }
    }

    /// The paper's PP-OTCP cost (SPEC §6), with `rho_r = rho`.
    #[must_use]
    pub fn paper() -> Self {
        Self {
            rho: vec![paper_ppf(); 4],
            alpha: vec![0.20, 0.25, 0.25, 0.25],
            k: vec![1.0, 0.3, 1.0, 1.0],
            h: vec![0.01; 4],
            beta: vec![10.0; 4],
            reference_ppf: ReferencePpf::SameAsError,
        }
    }

    /// The error funnel `|e_i| < alpha_i rho_i(t)`.
    ///
    /// # Errors
    /// Wrong lengths, or a PPF / `alpha` out of its domain.
    pub fn error_funnel<const N: usize>(&self) -> Result<Funnel<N>> {
        let alpha = to_array::<N>("prescribed.alpha", &self.alpha)?;
        let rho = build_ppfs::<N>("prescribed.rho", &self.rho)?;
        Ok(Funnel::new(alpha, rho)?)
    }

    /// The reference funnel `|x_ri| < beta_i rho_ri(t)`; `None` for [`ReferencePpf::None`].
    ///
    /// # Errors
    /// Wrong lengths, or a PPF / `beta` out of its domain.
    pub fn reference_funnel<const N: usize>(&self) -> Result<Option<Funnel<N>>> {
        let rho = match &self.reference_ppf {
            ReferencePpf::SameAsError => build_ppfs::<N>("prescribed.rho", &self.rho)?,
            ReferencePpf::Own(specs) => build_ppfs::<N>("prescribed.reference_ppf", specs)?,
            ReferencePpf::None => return Ok(None),
        };
        let beta = to_array::<N>("prescribed.beta", &self.beta)?;
        // The funnel names its weights `alpha[i]`; here they are `beta[i]`.
        Funnel::new(beta, rho)
            .map_err(|e| match e {
                ppf::Error::InvalidParameter {
                    field,
                    value,
                    reason,
                    ..
                } if field.key == "alpha" => {
                    let field = ppf::Field {
                        key: "beta",
                        ..field
                    };
                    ppf::Error::InvalidParameter {
                        name: field.to_string(),
                        field,
                        value,
                        reason,
                    }
                    .into()
                }
                other => other.into(),
            })
            .map(Some)
    }

    /// The barrier penalty `P(eta, t)`.
    ///
    /// # Errors
    /// As [`PrescribedSettings::error_funnel`], [`PrescribedSettings::reference_funnel`], and
    /// negative or non-finite weights `k`, `h`.
    pub fn penalty<const N: usize>(&self) -> Result<BarrierPenalty<N>> {
        let k = to_array::<N>("prescribed.k", &self.k)?;
        let penalty = BarrierPenalty::new(self.error_funnel::<N>()?, k)?;
        Ok(match self.reference_funnel::<N>()? {
            Some(rf) => {
                let h = to_array::<N>("prescribed.h", &self.h)?;
                penalty.with_reference(rf, h)?
            }
            None => penalty,
        })
    }
}

impl CostSettings {
    /// Builds the running cost with input weight `r`.
    ///
    /// # Errors
    /// As [`ControllerSettings::validate`].
    pub fn build<const N: usize, const M: usize>(
        &self,
        r: SMatrix<f64, M, M>,
    ) -> Result<RunningCost<N, M>> {
        match self {
            CostSettings::Quadratic { q } => {
                check_len((Field::key("cost.q"), "cost.q (diagonal of Q)"), N, q.len())?;
                check_diag_nonneg("cost.q", q)?;
                let mut qm = SMatrix::<f64, N, N>::zeros();
                for (i0, &v) in q.iter().enumerate() {
                    qm[(i0, i0)] = v;
                }
                RunningCost::quadratic(qm, r)
            }
            CostSettings::Prescribed(p) => RunningCost::prescribed(p.penalty::<N>()?, r),
        }
    }
}

/// Settings checked against the sizes `N`, `M`, with the running cost built.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidSettings<const N: usize, const M: usize> {
    settings: ControllerSettings,
    cost: RunningCost<N, M>,
    r: SMatrix<f64, M, M>,
}

impl<const N: usize, const M: usize> ValidSettings<N, M> {
    /// The settings as given.
    #[must_use]
    pub fn settings(&self) -> &ControllerSettings {
        &self.settings
    }

    /// The running cost.
    #[must_use]
    pub fn cost(&self) -> &RunningCost<N, M> {
        &self.cost
    }

    /// `R` (M × M, diagonal).
    #[must_use]
    pub fn r(&self) -> &SMatrix<f64, M, M> {
        &self.r
    }
}
