//! The controller's settings and the flat list of `f64` they are exported as.
//!
//! The list is what `cargo xtask run --export-embedded FILE` writes (one number per line, or a
//! C header of one array) and what [`Settings::from_flat`] reads; the entries are in the order
//! of [`layout`](crate::layout). Every entry is a number so that a C program loads it with one
//! `fscanf("%lf")` loop or compiles it in; integers and flags are stored exactly as `f64`.

use crate::error::{invalid, Error, Field, Result};
use crate::layout as at;

/// The plant model of SPEC §3 (the controller's model of the 2-DoF manipulator).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant {
    /// Inertia parameters `p1, p2, p3`.
    pub p: [f64; 3],
    /// Viscous friction `fd1, fd2`.
    pub fd: [f64; 2],
    /// Static (tanh) friction `fs1, fs2`.
    pub fs: [f64; 2],
}

impl Plant {
    /// The paper's values (SPEC §3).
    pub const PAPER: Plant = Plant {
        p: [3.4743, 0.196, 0.242],
        fd: [5.3, 1.1],
        fs: [8.45, 2.35],
    };
}

/// A prescribed performance function `rho(t)` (SPEC §2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ppf {
    /// `rho(t) = rho`.
    Constant {
        /// `rho > 0`.
        rho: f64,
    },
    /// `rho(t) = (rho_0 - rho_inf) exp(-l t) + rho_inf`.
    Exponential {
        /// `rho_0 > rho_inf`.
        rho_0: f64,
        /// `rho_inf > 0`.
        rho_inf: f64,
        /// `l > 0` (1/s).
        l: f64,
    },
}

impl Ppf {
    /// `rho(t)`.
    #[must_use]
    pub fn value(&self, t: f64) -> f64 {
        match *self {
            Ppf::Constant { rho } => rho,
            Ppf::Exponential { rho_0, rho_inf, l } => {
                (rho_0 - rho_inf) * libm::exp(-l * t) + rho_inf
            }
        }
    }
}

/// The reference barrier of the prescribed cost (`|x_ri| < beta_i rho_ri(t)`, weights `h_i`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceBarrier {
    /// `rho_ri` (its own PPF, SPEC \[R2\]).
    pub rho: [Ppf; 4],
    /// `beta_i > 0`.
    pub beta: [f64; 4],
    /// `h_i >= 0`.
    pub h: [f64; 4],
}

/// The state part of the running cost.
// Without an allocator there is nothing to box the larger variant into.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cost {
    /// `e^T Q e` (row-major `Q`, symmetric positive semi-definite).
    Quadratic {
        /// `Q`.
        q: [[f64; 4]; 4],
    },
    /// `P(eta, t)` of SPEC §2.
    Prescribed {
        /// The error funnel's `rho_i`.
        rho: [Ppf; 4],
        /// `alpha_i > 0`.
        alpha: [f64; 4],
        /// `k_i >= 0`.
        k: [f64; 4],
        /// The reference barrier, if any.
        reference: Option<ReferenceBarrier>,
    },
}

/// What a step-size check that fails does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepCheck {
    /// Return [`Error::StepTooLarge`].
    Error,
    /// Go on (the stiffness is still reported by [`crate::Controller::stiffness`]).
    Warn,
    /// No check.
    Off,
}

/// The update law (SPEC §4): `Gamma = gamma I`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Law {
    /// `k_c >= 0`.
    pub k_c: f64,
    /// `k_e >= 0`.
    pub k_e: f64,
    /// `Gamma = gamma I`, `gamma > 0`.
    pub gamma: f64,
    /// Leakage `sigma >= 0` towards `W0`.
    pub leakage: f64,
    /// Vamvoudakis–Lewis normalisation `1/(1 + |Y|^2)^2`.
    pub normalise: bool,
    /// The step-size check.
    pub step_check: StepCheck,
}

/// The replay reading (SPEC \[R5\]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Replay {
    /// `(Y_l, Theta_l)` as recorded (not implemented here: [`Error::Unsupported`] when learning).
    Frozen,
    /// Re-evaluated under the current policy.
    Reevaluated,
}

/// The recording rule (SPEC §4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Recorder {
    /// Singular-value maximisation (needs an SVD: [`Error::Unsupported`] when learning).
    SvMax {
        /// Novelty threshold.
        eps_new: f64,
    },
    /// SPEC \[R6\]'s rank-aware variant (needs an SVD: [`Error::Unsupported`] when learning).
    SvMaxRank {
        /// Which singular value.
        rank: usize,
        /// Novelty threshold.
        eps_new: f64,
    },
    /// The points offered at `t = 0, period, 2 period, ...` until full; with `sliding`, a full
    /// buffer replaces its oldest point.
    Schedule {
        /// `period > 0` (s).
        period: f64,
        /// Sliding window.
        sliding: bool,
    },
}

/// The experience buffer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Buffer {
    /// Slots `P >= 1`.
    pub capacity: usize,
    /// Reading of the replayed term.
    pub replay: Replay,
    /// Recording rule.
    pub recorder: Recorder,
    /// Interval between offers (s, > 0).
    pub record_period: f64,
    /// Time of the first offer (s, >= 0).
    pub record_start: f64,
}

/// Largest exponent of a basis monomial this crate evaluates.
pub const MAX_EXPONENT: u8 = 8;

/// A polynomial basis of at most `NF` features on `eta` (8 components): feature `k` is
/// `scales[k] * prod_d eta_d^exponents[k][d]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Basis<const NF: usize> {
    /// Number of features in use (`1..=NF`).
    pub n: usize,
    /// Exponents (`<= MAX_EXPONENT`), one row per feature.
    pub exponents: [[u8; 8]; NF],
    /// Scales (finite, non-zero).
    pub scales: [f64; NF],
}

impl<const NF: usize> Basis<NF> {
    /// The paper's 23 features (SPEC §4), in its order, all multiplied by ½.
    ///
    /// # Errors
    /// [`Error::Unsupported`] (`Features`) if `NF < 23`.
    pub fn paper() -> Result<Self> {
        if NF < 23 {
            return Err(Error::Unsupported {
                field: Field::Features,
                value: 23.0,
            });
        }
        let mut b = Basis {
            n: 0,
            exponents: [[0; 8]; NF],
            scales: [0.0; NF],
        };
        let mut push = |e: &[(usize, u8)], s: f64| {
            for &(d, a) in e {
                b.exponents[b.n][d] = a;
            }
            b.scales[b.n] = s;
            b.n += 1;
        };
        push(&[(0, 2)], 0.5);
        push(&[(1, 2)], 0.5);
        push(&[(0, 1), (2, 1)], 1.0);
        push(&[(0, 1), (3, 1)], 1.0);
        push(&[(1, 1), (2, 1)], 1.0);
        push(&[(1, 1), (3, 1)], 1.0);
        push(&[(0, 2), (1, 2)], 0.5);
        for i in 0..4 {
            for j in 4..8 {
                push(&[(i, 2), (j, 2)], 0.5);
            }
        }
        Ok(b)
    }
}

/// Everything the controller is built from: exported by the host, read by
/// [`Settings::from_flat`], checked by [`Settings::validate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings<const NF: usize> {
    /// The controller's plant model.
    pub plant: Plant,
    /// Input weight `R` (row-major).
    pub r: [[f64; 2]; 2],
    /// The state cost.
    pub cost: Cost,
    /// The update law.
    pub law: Law,
    /// The buffer.
    pub buffer: Buffer,
    /// The basis.
    pub basis: Basis<NF>,
    /// Initial weights `W0` (also the leakage anchor), `basis.n` used.
    pub w0: [f64; NF],
    /// The weights at the end of the host's run (`metrics.json` `final_weights`), `basis.n`
    /// used: the learned policy to run frozen.
    pub w_final: [f64; NF],
}

impl<const NF: usize> Settings<NF> {
    /// The `pp` suite (scenarios/pp.toml) with the `Schedule` recorder (`period` 0.1 s) in place
    /// of SV-max: the paper's plant, reference barrier `rho_r = rho_0`, `k_c = 10`, `k_e = 1`,
    /// `P = 25`, re-evaluated replay, the paper's basis, and `w0` as both initial and final
    /// weights (the host exports the projected LQR `W0`; this constructor is for a target
    /// that compiles its settings in).
    ///
    /// # Errors
    /// [`Error::Unsupported`] if `NF < 23`.
    pub fn pp(w0: [f64; NF]) -> Result<Self> {
        let rho = Ppf::Exponential {
            rho_0: 1.047_197_551_196_597_6,
            rho_inf: 0.052_359_877_559_829_88,
            l: 0.1,
        };
        Ok(Settings {
            plant: Plant::PAPER,
            r: [[1.0, 0.0], [0.0, 1.0]],
            cost: Cost::Prescribed {
                rho: [rho; 4],
                alpha: [0.2, 0.25, 0.25, 0.25],
                k: [1.0, 0.3, 1.0, 1.0],
                reference: Some(ReferenceBarrier {
                    rho: [Ppf::Constant {
                        rho: 1.047_197_551_196_597_6,
                    }; 4],
                    beta: [10.0; 4],
                    h: [0.01; 4],
                }),
            },
            law: Law {
                k_c: 10.0,
                k_e: 1.0,
                gamma: 1.0,
                leakage: 0.0,
                normalise: false,
                step_check: StepCheck::Error,
            },
            buffer: Buffer {
                capacity: 25,
                replay: Replay::Reevaluated,
                recorder: Recorder::Schedule {
                    period: 0.1,
                    sliding: false,
                },
                record_period: 0.01,
                record_start: 0.0,
            },
            basis: Basis::paper()?,
            w0,
            w_final: w0,
        })
    }
}

/// Reads entry `i` (bounds already checked).
fn flag(v: f64, field: Field, entry: usize) -> Result<bool> {
    if v.to_bits() == 0.0f64.to_bits() {
        Ok(false)
    } else if v.to_bits() == 1.0f64.to_bits() {
        Ok(true)
    } else {
        Err(invalid(field, v, entry))
    }
}

/// An exact non-negative integer `<= max` at entry `entry`.
fn integer(v: f64, max: usize, field: Field, entry: usize) -> Result<usize> {
    if v.is_finite() && v >= 0.0 && v <= max as f64 && libm::floor(v).to_bits() == v.to_bits() {
        Ok(v as usize)
    } else {
        Err(invalid(field, v, entry))
    }
}

fn ppf_from(s: &[f64], entry: usize, field: Field) -> Result<Ppf> {
    match integer(s[0], 1, field, entry)? {
        0 => Ok(Ppf::Constant { rho: s[1] }),
        _ => Ok(Ppf::Exponential {
            rho_0: s[1],
            rho_inf: s[2],
            l: s[3],
        }),
    }
}

fn ppf_to(p: &Ppf, out: &mut [f64]) {
    match *p {
        Ppf::Constant { rho } => out.copy_from_slice(&[0.0, rho, 0.0, 0.0]),
        Ppf::Exponential { rho_0, rho_inf, l } => out.copy_from_slice(&[1.0, rho_0, rho_inf, l]),
    }
}

fn four(s: &[f64]) -> [f64; 4] {
    [s[0], s[1], s[2], s[3]]
}

impl<const NF: usize> Settings<NF> {
    /// The length of the exported list for `n` features ([`layout::len`](crate::layout::len)).
    #[must_use]
    pub fn flat_len(&self) -> usize {
        at::len(self.basis.n)
    }

    /// Reads the exported list and validates it ([`Settings::validate`]).
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] naming the field and the entry: a wrong version or length, a
    /// flag or integer that is not one, and every range check of [`Settings::validate`];
    /// [`Error::Unsupported`] (`Features`) for more than `NF` features.
    pub fn from_flat(s: &[f64]) -> Result<Self> {
        if s.len() < at::HEADER {
            return Err(invalid(Field::Length, s.len() as f64, at::LENGTH));
        }
        if s[at::VERSION].to_bits() != at::FORMAT_VERSION.to_bits() {
            return Err(invalid(Field::Version, s[at::VERSION], at::VERSION));
        }
        let n = integer(
            s[at::FEATURES],
            usize::from(u16::MAX),
            Field::Features,
            at::FEATURES,
        )?;
        if n > NF {
            return Err(Error::Unsupported {
                field: Field::Features,
                value: n as f64,
            });
        }
        let len = at::len(n);
        if s.len() != len || s[at::LENGTH].to_bits() != (len as f64).to_bits() {
            return Err(invalid(Field::Length, s[at::LENGTH], at::LENGTH));
        }
        let p = &s[at::PLANT..at::PLANT + 7];
        let plant = Plant {
            p: [p[0], p[1], p[2]],
            fd: [p[3], p[4]],
            fs: [p[5], p[6]],
        };
        let r = [[s[at::R], s[at::R + 1]], [s[at::R + 2], s[at::R + 3]]];
        let cost = match integer(s[at::COST_KIND], 1, Field::CostKind, at::COST_KIND)? {
            0 => {
                let mut q = [[0.0; 4]; 4];
                for (i, row) in q.iter_mut().enumerate() {
                    *row = four(&s[at::Q + 4 * i..]);
                }
                Cost::Quadratic { q }
            }
            _ => {
                let mut rho = [Ppf::Constant { rho: 1.0 }; 4];
                let mut rho_r = rho;
                for i in 0..4 {
                    let e = at::ERROR_PPF + 4 * i;
                    rho[i] = ppf_from(&s[e..e + 4], e, Field::ErrorPpf(i as u8))?;
                    let e = at::REFERENCE_PPF + 4 * i;
                    rho_r[i] = ppf_from(&s[e..e + 4], e, Field::ReferencePpf(i as u8))?;
                }
                let with_ref = flag(
                    s[at::REFERENCE_FLAG],
                    Field::ReferenceFlag,
                    at::REFERENCE_FLAG,
                )?;
                Cost::Prescribed {
                    rho,
                    alpha: four(&s[at::ALPHA..]),
                    k: four(&s[at::K..]),
                    reference: with_ref.then(|| ReferenceBarrier {
                        rho: rho_r,
                        beta: four(&s[at::BETA..]),
                        h: four(&s[at::H..]),
                    }),
                }
            }
        };
        let step_check = match integer(s[at::STEP_CHECK], 2, Field::StepCheck, at::STEP_CHECK)? {
            0 => StepCheck::Error,
            1 => StepCheck::Warn,
            _ => StepCheck::Off,
        };
        let law = Law {
            k_c: s[at::K_C],
            k_e: s[at::K_E],
            gamma: s[at::GAMMA],
            leakage: s[at::LEAKAGE],
            normalise: flag(s[at::NORMALISE], Field::Normalise, at::NORMALISE)?,
            step_check,
        };
        let capacity = integer(
            s[at::CAPACITY],
            usize::from(u16::MAX),
            Field::Capacity,
            at::CAPACITY,
        )?;
        let replay = match integer(s[at::REPLAY], 1, Field::Replay, at::REPLAY)? {
            0 => Replay::Frozen,
            _ => Replay::Reevaluated,
        };
        let (a, b) = (s[at::RECORDER + 1], s[at::RECORDER + 2]);
        let recorder = match integer(s[at::RECORDER], 2, Field::Recorder, at::RECORDER)? {
            0 => Recorder::SvMax { eps_new: a },
            1 => Recorder::SvMaxRank {
                rank: integer(b, usize::from(u16::MAX), Field::Recorder, at::RECORDER + 2)?,
                eps_new: a,
            },
            _ => Recorder::Schedule {
                period: a,
                sliding: flag(b, Field::Recorder, at::RECORDER + 2)?,
            },
        };
        let buffer = Buffer {
            capacity,
            replay,
            recorder,
            record_period: s[at::RECORD_PERIOD],
            record_start: s[at::RECORD_START],
        };
        let mut basis = Basis {
            n,
            exponents: [[0; 8]; NF],
            scales: [0.0; NF],
        };
        let (mut w0, mut w_final) = ([0.0; NF], [0.0; NF]);
        for k in 0..n {
            let e = at::BASIS + 9 * k;
            for d in 0..8 {
                basis.exponents[k][d] = integer(
                    s[e + d],
                    usize::from(MAX_EXPONENT),
                    Field::Feature(k as u16),
                    e + d,
                )? as u8;
            }
            basis.scales[k] = s[e + 8];
            w0[k] = s[at::w0(n) + k];
            w_final[k] = s[at::w_final(n) + k];
        }
        let settings = Settings {
            plant,
            r,
            cost,
            law,
            buffer,
            basis,
            w0,
            w_final,
        };
        settings.validate_at(true)?;
        Ok(settings)
    }

    /// Writes the list into `out` (length [`Settings::flat_len`]); the inverse of
    /// [`Settings::from_flat`].
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] (`Length`) if `out` has another length.
    pub fn to_flat(&self, out: &mut [f64]) -> Result<()> {
        let n = self.basis.n;
        if out.len() != at::len(n) || n > NF {
            return Err(invalid(Field::Length, out.len() as f64, usize::MAX));
        }
        out.fill(0.0);
        out[at::VERSION] = at::FORMAT_VERSION;
        out[at::LENGTH] = at::len(n) as f64;
        let p = &self.plant;
        out[at::PLANT..at::PLANT + 7]
            .copy_from_slice(&[p.p[0], p.p[1], p.p[2], p.fd[0], p.fd[1], p.fs[0], p.fs[1]]);
        out[at::R..at::R + 4].copy_from_slice(&[
            self.r[0][0],
            self.r[0][1],
            self.r[1][0],
            self.r[1][1],
        ]);
        match &self.cost {
            Cost::Quadratic { q } => {
                out[at::COST_KIND] = 0.0;
                for (i, row) in q.iter().enumerate() {
                    out[at::Q + 4 * i..at::Q + 4 * i + 4].copy_from_slice(row);
                }
            }
            Cost::Prescribed {
                rho,
                alpha,
                k,
                reference,
            } => {
                out[at::COST_KIND] = 1.0;
                for (i, r) in rho.iter().enumerate() {
                    ppf_to(
                        r,
                        &mut out[at::ERROR_PPF + 4 * i..at::ERROR_PPF + 4 * i + 4],
                    );
                }
                out[at::ALPHA..at::ALPHA + 4].copy_from_slice(alpha);
                out[at::K..at::K + 4].copy_from_slice(k);
                match reference {
                    Some(rb) => {
                        out[at::REFERENCE_FLAG] = 1.0;
                        for (i, r) in rb.rho.iter().enumerate() {
                            ppf_to(
                                r,
                                &mut out[at::REFERENCE_PPF + 4 * i..at::REFERENCE_PPF + 4 * i + 4],
                            );
                        }
                        out[at::BETA..at::BETA + 4].copy_from_slice(&rb.beta);
                        out[at::H..at::H + 4].copy_from_slice(&rb.h);
                    }
                    None => {
                        // Unused but well-formed: constant PPFs of 1.
                        for i in 0..4 {
                            ppf_to(
                                &Ppf::Constant { rho: 1.0 },
                                &mut out[at::REFERENCE_PPF + 4 * i..at::REFERENCE_PPF + 4 * i + 4],
                            );
                        }
                    }
                }
            }
        }
        if let Cost::Quadratic { .. } = self.cost {
            for i in 0..4 {
                ppf_to(
                    &Ppf::Constant { rho: 1.0 },
                    &mut out[at::ERROR_PPF + 4 * i..at::ERROR_PPF + 4 * i + 4],
                );
                ppf_to(
                    &Ppf::Constant { rho: 1.0 },
                    &mut out[at::REFERENCE_PPF + 4 * i..at::REFERENCE_PPF + 4 * i + 4],
                );
            }
        }
        let l = &self.law;
        out[at::K_C] = l.k_c;
        out[at::K_E] = l.k_e;
        out[at::GAMMA] = l.gamma;
        out[at::LEAKAGE] = l.leakage;
        out[at::NORMALISE] = f64::from(u8::from(l.normalise));
        out[at::STEP_CHECK] = match l.step_check {
            StepCheck::Error => 0.0,
            StepCheck::Warn => 1.0,
            StepCheck::Off => 2.0,
        };
        let b = &self.buffer;
        out[at::CAPACITY] = b.capacity as f64;
        out[at::REPLAY] = match b.replay {
            Replay::Frozen => 0.0,
            Replay::Reevaluated => 1.0,
        };
        let rec = match b.recorder {
            Recorder::SvMax { eps_new } => [0.0, eps_new, 0.0],
            Recorder::SvMaxRank { rank, eps_new } => [1.0, eps_new, rank as f64],
            Recorder::Schedule { period, sliding } => [2.0, period, f64::from(u8::from(sliding))],
        };
        out[at::RECORDER..at::RECORDER + 3].copy_from_slice(&rec);
        out[at::RECORD_PERIOD] = b.record_period;
        out[at::RECORD_START] = b.record_start;
        out[at::FEATURES] = n as f64;
        for k in 0..n {
            let e = at::BASIS + 9 * k;
            for d in 0..8 {
                out[e + d] = f64::from(self.basis.exponents[k][d]);
            }
            out[e + 8] = self.basis.scales[k];
            out[at::w0(n) + k] = self.w0[k];
            out[at::w_final(n) + k] = self.w_final[k];
        }
        Ok(())
    }

    /// Checks every range (the host's rules): plant parameters (`p_i > 0`, frictions `>= 0`,
    /// `M(q)` positive definite for every `q2`), `R` symmetric positive definite, `Q`
    /// symmetric positive semi-definite, PPFs (`rho_0 > rho_inf > 0`, `l > 0`, constant `rho
    /// > 0`), `alpha, beta > 0`, `k, h >= 0`, the law (`k_c, k_e, sigma >= 0`, `gamma > 0`),
    /// the buffer (`capacity >= 1`, periods `> 0`, `record_start >= 0`, `eps_new` in (0, 1)),
    /// the basis (`n` in `1..=NF`, scales finite and non-zero, exponents `<= MAX_EXPONENT`,
    /// no two features alike), and finite `W0`, final weights. Errors carry the list entry.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for the first value out of range.
    pub fn validate(&self) -> Result<()> {
        self.validate_at(false)
    }

    fn validate_at(&self, from_list: bool) -> Result<()> {
        let e = |entry: usize| if from_list { entry } else { usize::MAX };
        let bad = |field, value, entry| Err(invalid(field, value, e(entry)));
        let finite_pos = |v: f64| v.is_finite() && v > 0.0;
        let finite_nonneg = |v: f64| v.is_finite() && v >= 0.0;
        let p = &self.plant;
        let params = [p.p[0], p.p[1], p.p[2], p.fd[0], p.fd[1], p.fs[0], p.fs[1]];
        for (i, &v) in params.iter().enumerate() {
            let ok = if i < 3 {
                finite_pos(v)
            } else {
                finite_nonneg(v)
            };
            if !ok {
                return bad(Field::Plant(i as u8), v, at::PLANT + i);
            }
        }
        let det_min = p.p[0] * p.p[1] - p.p[1] * p.p[1] - p.p[2] * p.p[2];
        if !finite_pos(det_min) {
            return bad(Field::Plant(2), det_min, at::PLANT + 2);
        }
        let r = &self.r;
        for (k, &v) in [r[0][0], r[0][1], r[1][0], r[1][1]].iter().enumerate() {
            if !v.is_finite() {
                return bad(Field::R, v, at::R + k);
            }
        }
        let scale = libm::fmax(
            libm::fmax(libm::fabs(r[0][0]), libm::fabs(r[1][1])),
            libm::fmax(libm::fabs(r[0][1]), 1.0),
        );
        if libm::fabs(r[0][1] - r[1][0]) > 1e-12 * scale {
            return bad(Field::R, r[0][1] - r[1][0], at::R + 1);
        }
        let det_r = r[0][0] * r[1][1] - r[0][1] * r[1][0];
        if !(r[0][0] > 0.0 && det_r > 0.0) {
            return bad(Field::R, det_r, at::R);
        }
        match &self.cost {
            Cost::Quadratic { q } => {
                let mut amax: f64 = 1.0;
                for i in 0..4 {
                    for j in 0..4 {
                        if !q[i][j].is_finite() {
                            return bad(Field::Q, q[i][j], at::Q + 4 * i + j);
                        }
                        amax = libm::fmax(amax, libm::fabs(q[i][j]));
                    }
                }
                for i in 0..4 {
                    for j in 0..i {
                        if libm::fabs(q[i][j] - q[j][i]) > 1e-12 * amax {
                            return bad(Field::Q, q[i][j] - q[j][i], at::Q + 4 * i + j);
                        }
                    }
                }
                if let Some(pivot) = cholesky_fails(q, 1e-12 * amax) {
                    return bad(Field::Q, pivot, at::Q);
                }
            }
            Cost::Prescribed {
                rho,
                alpha,
                k,
                reference,
            } => {
                for i in 0..4 {
                    check_ppf(&rho[i], Field::ErrorPpf(i as u8), e(at::ERROR_PPF + 4 * i))?;
                    if !finite_pos(alpha[i]) {
                        return bad(Field::Alpha(i as u8), alpha[i], at::ALPHA + i);
                    }
                    if !finite_nonneg(k[i]) {
                        return bad(Field::K(i as u8), k[i], at::K + i);
                    }
                }
                if let Some(rb) = reference {
                    for i in 0..4 {
                        check_ppf(
                            &rb.rho[i],
                            Field::ReferencePpf(i as u8),
                            e(at::REFERENCE_PPF + 4 * i),
                        )?;
                        if !finite_pos(rb.beta[i]) {
                            return bad(Field::Beta(i as u8), rb.beta[i], at::BETA + i);
                        }
                        if !finite_nonneg(rb.h[i]) {
                            return bad(Field::H(i as u8), rb.h[i], at::H + i);
                        }
                    }
                }
            }
        }
        let l = &self.law;
        for (field, v, entry) in [
            (Field::KC, l.k_c, at::K_C),
            (Field::KE, l.k_e, at::K_E),
            (Field::Leakage, l.leakage, at::LEAKAGE),
        ] {
            if !finite_nonneg(v) {
                return bad(field, v, entry);
            }
        }
        if !finite_pos(l.gamma) {
            return bad(Field::Gamma, l.gamma, at::GAMMA);
        }
        let b = &self.buffer;
        if b.capacity == 0 {
            return bad(Field::Capacity, 0.0, at::CAPACITY);
        }
        if !finite_pos(b.record_period) {
            return bad(Field::RecordPeriod, b.record_period, at::RECORD_PERIOD);
        }
        if !finite_nonneg(b.record_start) {
            return bad(Field::RecordStart, b.record_start, at::RECORD_START);
        }
        let n = self.basis.n;
        match b.recorder {
            Recorder::SvMax { eps_new } | Recorder::SvMaxRank { eps_new, .. }
                if !(eps_new.is_finite() && eps_new > 0.0 && eps_new < 1.0) =>
            {
                return bad(Field::Recorder, eps_new, at::RECORDER + 1);
            }
            Recorder::SvMaxRank { rank, .. } if rank == 0 || rank > b.capacity.min(n) => {
                return bad(Field::Recorder, rank as f64, at::RECORDER + 2);
            }
            Recorder::Schedule { period, .. } if !finite_pos(period) => {
                return bad(Field::Recorder, period, at::RECORDER + 1);
            }
            _ => {}
        }
        if n == 0 || n > NF {
            return bad(Field::Features, n as f64, at::FEATURES);
        }
        for k in 0..n {
            let s = self.basis.scales[k];
            if !s.is_finite()
                || s.to_bits() == 0.0f64.to_bits()
                || s.to_bits() == (-0.0f64).to_bits()
            {
                return bad(Field::Feature(k as u16), s, at::BASIS + 9 * k + 8);
            }
            for d in 0..8 {
                let a = self.basis.exponents[k][d];
                if a > MAX_EXPONENT {
                    return bad(
                        Field::Feature(k as u16),
                        f64::from(a),
                        at::BASIS + 9 * k + d,
                    );
                }
            }
            for j in 0..k {
                if self.basis.exponents[j] == self.basis.exponents[k] {
                    return bad(Field::Feature(k as u16), j as f64, at::BASIS + 9 * k);
                }
            }
            if !self.w0[k].is_finite() {
                return bad(Field::W0(k as u16), self.w0[k], at::w0(n) + k);
            }
            if !self.w_final[k].is_finite() {
                return bad(Field::WFinal(k as u16), self.w_final[k], at::w_final(n) + k);
            }
        }
        Ok(())
    }
}

fn check_ppf(p: &Ppf, field: Field, entry: usize) -> Result<()> {
    match *p {
        Ppf::Constant { rho } => {
            if !(rho.is_finite() && rho > 0.0) {
                return Err(invalid(field, rho, entry));
            }
        }
        Ppf::Exponential { rho_0, rho_inf, l } => {
            if !(rho_inf.is_finite() && rho_inf > 0.0) {
                return Err(invalid(field, rho_inf, entry));
            }
            if !(rho_0.is_finite() && rho_0 > rho_inf) {
                return Err(invalid(field, rho_0, entry));
            }
            if !(l.is_finite() && l > 0.0) {
                return Err(invalid(field, l, entry));
            }
        }
    }
    Ok(())
}

/// `Some(pivot)` unless `Q + tol I` has a Cholesky factor (`Q` positive semi-definite to
/// `tol`).
fn cholesky_fails(q: &[[f64; 4]; 4], tol: f64) -> Option<f64> {
    let mut l = [[0.0; 4]; 4];
    for j in 0..4 {
        let mut d = q[j][j] + tol;
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if d.is_nan() || d <= 0.0 {
            return Some(d);
        }
        let dj = libm::sqrt(d);
        l[j][j] = dj;
        for i in j + 1..4 {
            let mut s = q[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s / dj;
        }
    }
    None
}
