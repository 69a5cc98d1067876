//! The host side (feature `host`): the embedded [`Settings`] from the workspace's controller
//! settings, and the exported list as text or as a C header.
#![allow(clippy::needless_range_loop)]

use std::fmt::Write as _;
use std::format;
use std::string::String;
use std::vec::Vec;

use crate::settings::{
    Basis, Buffer, Cost, Law, Plant, Ppf, Recorder, ReferenceBarrier, Replay, Settings, StepCheck,
    MAX_EXPONENT,
};

/// The largest basis the export writes (features).
pub const MAX_EXPORT_FEATURES: usize = 256;

/// Why the host's settings have no embedded form.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportError(pub String);

impl std::fmt::Display for ExportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "embedded export: {}", self.0)
    }
}

impl std::error::Error for ExportError {}

fn err<T>(msg: impl Into<String>) -> Result<T, ExportError> {
    Err(ExportError(msg.into()))
}

fn ppf_of(p: &ppf::AnyPpf) -> Ppf {
    match p {
        ppf::AnyPpf::Exponential(e) => Ppf::Exponential {
            rho_0: e.rho_0(),
            rho_inf: e.rho_inf(),
            l: e.l(),
        },
        ppf::AnyPpf::Constant(c) => Ppf::Constant { rho: c.rho() },
    }
}

/// The embedded settings of the paper's manipulator controller with model `plant`, settings
/// `settings`, a basis given by its exponent vectors and scales, initial weights `w0` and the
/// run's final weights `w_final`.
///
/// # Errors
/// [`ExportError`] for what the embedded controller cannot represent (a non-scalar `Gamma`, an
/// exponent above [`MAX_EXPONENT`], more than [`MAX_EXPORT_FEATURES`] features), for
/// mismatched lengths, and for settings that do not validate (the embedded checks, with the
/// field and entry).
pub fn settings_from(
    plant: &[f64; 7],
    settings: &control::ControllerSettings,
    exponents: &[[u32; 8]],
    scales: &[f64],
    w0: &[f64],
    w_final: &[f64],
) -> Result<Settings<MAX_EXPORT_FEATURES>, ExportError> {
    let n = exponents.len();
    if n > MAX_EXPORT_FEATURES {
        return err(format!(
            "{n} basis features (at most {MAX_EXPORT_FEATURES})"
        ));
    }
    if scales.len() != n || w0.len() != n || w_final.len() != n {
        return err(format!(
            "lengths differ: {n} exponent vectors, {} scales, {} W0, {} final weights",
            scales.len(),
            w0.len(),
            w_final.len()
        ));
    }
    let valid = settings
        .validate::<4, 2>()
        .map_err(|e| ExportError(format!("controller settings: {e}")))?;
    let r = valid.r();
    let cost = match valid.cost().state() {
        control::StateCost::Quadratic(q) => Cost::Quadratic {
            q: core::array::from_fn(|i| core::array::from_fn(|j| q[(i, j)])),
        },
        control::StateCost::Prescribed(p) => {
            let f = p.error_funnel();
            let reference = match (p.reference_funnel(), p.h()) {
                (Some(rf), Some(h)) => Some(ReferenceBarrier {
                    rho: core::array::from_fn(|i| ppf_of(rf.ppf(i))),
                    beta: *rf.alpha(),
                    h: *h,
                }),
                _ => None,
            };
            Cost::Prescribed {
                rho: core::array::from_fn(|i| ppf_of(f.ppf(i))),
                alpha: *f.alpha(),
                k: *p.k(),
                reference,
            }
        }
    };
    let l = &settings.law;
    if let critic::LawRule::PolicyIteration(_) = l.rule {
        return err(
            "controller.law.rule: the policy-iteration rule (rollouts on the model between steps) is not in the embedded step; export a scenario with the paper's law",
        );
    }
    let gamma = match &l.gamma {
        critic::GammaSpec::Identity { scale } => *scale,
        other => return err(format!("Gamma must be scale * I (got {other:?})")),
    };
    let law = Law {
        k_c: l.k_c,
        k_e: l.k_e,
        gamma,
        leakage: l.leakage,
        normalise: l.normalise,
        step_check: match l.step_check {
            critic::StepCheck::Error => StepCheck::Error,
            critic::StepCheck::Warn => StepCheck::Warn,
            critic::StepCheck::Off => StepCheck::Off,
        },
    };
    let b = &settings.buffer;
    let buffer = Buffer {
        capacity: b.capacity,
        replay: match b.replay {
            critic::Replay::Frozen => Replay::Frozen,
            critic::Replay::Reevaluated => Replay::Reevaluated,
        },
        recorder: match b.recorder {
            critic::RecorderKind::SvMax { eps_new } => Recorder::SvMax { eps_new },
            critic::RecorderKind::SvMaxRank { rank, eps_new } => {
                Recorder::SvMaxRank { rank, eps_new }
            }
            critic::RecorderKind::Schedule { period } => Recorder::Schedule {
                period,
                sliding: b.sliding,
            },
        },
        record_period: b.record_period,
        record_start: b.record_start,
    };
    let mut basis = Basis {
        n,
        exponents: [[0; 8]; MAX_EXPORT_FEATURES],
        scales: [0.0; MAX_EXPORT_FEATURES],
    };
    let (mut w0a, mut wfa) = ([0.0; MAX_EXPORT_FEATURES], [0.0; MAX_EXPORT_FEATURES]);
    for k in 0..n {
        for d in 0..8 {
            let a = exponents[k][d];
            if a > u32::from(MAX_EXPONENT) {
                return err(format!(
                    "feature {} has exponent {a} on eta_{} (at most {MAX_EXPONENT})",
                    k + 1,
                    d + 1
                ));
            }
            basis.exponents[k][d] = a as u8;
        }
        basis.scales[k] = scales[k];
        w0a[k] = w0[k];
        wfa[k] = w_final[k];
    }
    let s = Settings {
        plant: Plant {
            p: [plant[0], plant[1], plant[2]],
            fd: [plant[3], plant[4]],
            fs: [plant[5], plant[6]],
        },
        r: [[r[(0, 0)], r[(0, 1)]], [r[(1, 0)], r[(1, 1)]]],
        cost,
        law,
        buffer,
        basis,
        w0: w0a,
        w_final: wfa,
    };
    s.validate()
        .map_err(|e| ExportError(format!("the embedded checks: {e}")))?;
    Ok(s)
}

/// The exported list of `settings`.
#[must_use]
pub fn flat<const NF: usize>(settings: &Settings<NF>) -> Vec<f64> {
    let mut out = std::vec![0.0; settings.flat_len()];
    // The length is the one to_flat asks for.
    if settings.to_flat(&mut out).is_err() {
        out.clear();
    }
    out
}

/// The list as text: one number per line, each the shortest decimal that reads back to the
/// same `f64` (`strtod`/`fscanf("%lf")` round-trip them exactly).
#[must_use]
pub fn flat_text(list: &[f64]) -> String {
    let mut s = String::with_capacity(list.len() * 24);
    for v in list {
        let _ = writeln!(s, "{v:e}");
    }
    s
}

/// The list as a C header defining `static const double <name>[<len>]` and `<NAME>_LEN`
/// (for a target without a file system: compile the settings in).
#[must_use]
pub fn flat_header(list: &[f64], name: &str, source: &str) -> String {
    let upper = name.to_ascii_uppercase();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "/* Generated by `cargo xtask run --export-embedded`: the settings and weights of {source}\n   for prescribed-embedded (layout: crates/embedded/src/lib.rs, module `layout`). */"
    );
    let _ = writeln!(s, "#ifndef {upper}_H\n#define {upper}_H");
    let _ = writeln!(s, "#define {upper}_LEN {}", list.len());
    let _ = writeln!(s, "static const double {name}[{upper}_LEN] = {{");
    for v in list {
        let _ = writeln!(s, "    {v:e},");
    }
    let _ = writeln!(s, "}};\n#endif");
    s
}

fn ppf_spec(p: &Ppf) -> ppf::PpfSpec {
    match *p {
        Ppf::Constant { rho } => ppf::PpfSpec::Constant { rho },
        Ppf::Exponential { rho_0, rho_inf, l } => ppf::PpfSpec::Exponential { rho_0, rho_inf, l },
    }
}

/// The host's controller for `settings` (the inverse of [`settings_from`]): the paper's
/// manipulator as model, the paper's reference, the basis of `settings`, and the weights
/// `weights` as `W0` (given). What `sim::simulate` runs to check the embedded controller
/// against, from the exported numbers alone.
///
/// # Errors
/// [`ExportError`] for an `R` or `Q` that is not diagonal (the host's settings take
/// diagonals), weights of the wrong length, and the host's own errors.
pub fn host_controller<const NF: usize>(
    settings: &Settings<NF>,
    weights: &[f64],
) -> Result<
    control::Controller<
        dynamics::Manipulator,
        dynamics::PaperReference,
        critic::PolynomialBasis<8>,
        4,
        2,
        8,
    >,
    ExportError,
> {
    let n = settings.basis.n;
    if weights.len() != n {
        return err(format!("{} weights for {n} features", weights.len()));
    }
    let r = &settings.r;
    if r[0][1].to_bits() != 0.0f64.to_bits() || r[1][0].to_bits() != 0.0f64.to_bits() {
        return err("R must be diagonal for the host's settings");
    }
    let cost = match &settings.cost {
        Cost::Quadratic { q } => {
            for i in 0..4 {
                for j in 0..4 {
                    if i != j && q[i][j].to_bits() != 0.0f64.to_bits() {
                        return err("Q must be diagonal for the host's settings");
                    }
                }
            }
            control::CostSettings::Quadratic {
                q: (0..4).map(|i| q[i][i]).collect(),
            }
        }
        Cost::Prescribed {
            rho,
            alpha,
            k,
            reference,
        } => control::CostSettings::Prescribed(control::PrescribedSettings {
            rho: rho.iter().map(ppf_spec).collect(),
            alpha: alpha.to_vec(),
            k: k.to_vec(),
            h: reference.map_or(std::vec![0.0; 4], |rb| rb.h.to_vec()),
            beta: reference.map_or(std::vec![1.0; 4], |rb| rb.beta.to_vec()),
            reference_ppf: match reference {
                Some(rb) => control::ReferencePpf::Own(rb.rho.iter().map(ppf_spec).collect()),
                None => control::ReferencePpf::None,
            },
        }),
    };
    let l = &settings.law;
    let law = critic::LawSettings {
        k_c: l.k_c,
        k_e: l.k_e,
        gamma: critic::GammaSpec::Identity { scale: l.gamma },
        normalise: l.normalise,
        step_check: match l.step_check {
            StepCheck::Error => critic::StepCheck::Error,
            StepCheck::Warn => critic::StepCheck::Warn,
            StepCheck::Off => critic::StepCheck::Off,
        },
        leakage: l.leakage,
        rule: critic::LawRule::Paper,
    };
    let b = &settings.buffer;
    let (recorder, sliding) = match b.recorder {
        Recorder::SvMax { eps_new } => (critic::RecorderKind::SvMax { eps_new }, false),
        Recorder::SvMaxRank { rank, eps_new } => {
            (critic::RecorderKind::SvMaxRank { rank, eps_new }, false)
        }
        Recorder::Schedule { period, sliding } => {
            (critic::RecorderKind::Schedule { period }, sliding)
        }
    };
    let buffer = critic::BufferSettings {
        capacity: b.capacity,
        recorder,
        replay: match b.replay {
            Replay::Frozen => critic::Replay::Frozen,
            Replay::Reevaluated => critic::Replay::Reevaluated,
        },
        normalise: l.normalise,
        record_period: b.record_period,
        record_start: b.record_start,
        sliding,
        ..critic::BufferSettings::default()
    };
    let cs = control::ControllerSettings {
        cost,
        r: std::vec![r[0][0], r[1][1]],
        law,
        buffer,
        initial_weights: control::InitialWeights::Given(weights.to_vec()),
    };
    let p = &settings.plant;
    let plant = dynamics::ManipulatorParams {
        p1: p.p[0],
        p2: p.p[1],
        p3: p.p[2],
        fd1: p.fd[0],
        fd2: p.fd[1],
        fs1: p.fs[0],
        fs2: p.fs[1],
    }
    .validate()
    .map_err(|e| ExportError(format!("plant: {e}")))?;
    let exps: Vec<[u32; 8]> = (0..n)
        .map(|k| core::array::from_fn(|d| u32::from(settings.basis.exponents[k][d])))
        .collect();
    let basis = critic::PolynomialBasis::<8>::new(exps, settings.basis.scales[..n].to_vec())
        .map_err(|e| ExportError(format!("basis: {e}")))?;
    control::Controller::with_initial_weights(plant, dynamics::PaperReference, basis, &cs)
        .map_err(|e| ExportError(format!("host controller: {e}")))
}
