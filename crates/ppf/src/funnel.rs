//! Funnels `|s_i(t)| < alpha_i rho_i(t)` and their membership test.

use nalgebra::SVector;

use crate::{AnyPpf, Error, Field, Ppf, Result};

/// Per-component funnel `|s_i(t)| < alpha_i rho_i(t)` (paper eq. (3)).
///
/// `alpha_i > 0` is dimensionless (or carries the unit ratio between the signal and `rho`);
/// the bound `alpha_i rho_i(t)` has the unit of the signal `s`. The interval is **open**: a
/// signal exactly on the bound is outside.
///
/// ```
/// use nalgebra::Vector2;
/// use ppf::{ExponentialPpf, Funnel};
/// let f = Funnel::uniform([0.2, 0.25], ExponentialPpf::paper())?;
/// assert!(f.contains(&Vector2::new(0.1, -0.1), 0.0));
/// assert!(f.check(&Vector2::new(0.1, -0.3), 0.0).is_err()); // |s2| >= 0.25 * 60π/180
/// # Ok::<(), ppf::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Funnel<const N: usize, P: Ppf = AnyPpf> {
    alpha: [f64; N],
    ppf: [P; N],
    /// Per component, the first component whose PPF is the same function
    /// ([`Ppf::same_as`]; itself when none before it is): the bounds evaluate each distinct
    /// PPF once per time (the paper's four equal exponentials: one `exp`, not four).
    first_same: [usize; N],
}

/// Which barrier a check belongs to: decides the error variant and the signal's name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Role {
    /// A generic signal `s` ([`Error::BarrierViolated`]).
    Signal,
    /// The tracking error `e` ([`Error::BarrierViolated`]).
    Error,
    /// The reference `x_r` ([`Error::ReferenceBarrierViolated`]).
    Reference,
}

impl Role {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Role::Signal => "s",
            Role::Error => "e",
            Role::Reference => "x_r",
        }
    }

    pub(crate) fn violation(self, index: usize, time: f64, value: f64, bound: f64) -> Error {
        match self {
            Role::Signal | Role::Error => Error::BarrierViolated {
                index,
                time,
                value,
                bound,
            },
            Role::Reference => Error::ReferenceBarrierViolated {
                index,
                time,
                value,
                bound,
            },
        }
    }
}

/// `Err(NonFinite)` for a non-finite time.
pub(crate) fn finite_time(t: f64) -> Result<()> {
    if t.is_finite() {
        Ok(())
    } else {
        Err(Error::NonFinite {
            name: "t",
            index: 0,
            time: t,
            value: t,
        })
    }
}

/// `Err(NonFinite)` naming the first non-finite component (1-based).
pub(crate) fn finite_vector<const N: usize>(
    name: &'static str,
    s: &SVector<f64, N>,
    t: f64,
) -> Result<()> {
    match s.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i0) => Err(Error::NonFinite {
            name,
            index: i0 + 1,
            time: t,
            value: s[i0],
        }),
    }
}

impl<const N: usize, P: Ppf + Clone> Funnel<N, P> {
    /// Builds a funnel with one `alpha_i` and one PPF per component.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] named `alpha[i]` (1-based) if `alpha_i` is not finite and
    /// positive, or `rho[i](0)` if a PPF's value at `t = 0` is not finite and positive (a cheap
    /// sanity check of user-supplied [`Ppf`] implementations).
    pub fn new(alpha: [f64; N], ppf: [P; N]) -> Result<Self> {
        for (i0, &a) in alpha.iter().enumerate() {
            if !(a.is_finite() && a > 0.0) {
                return Err(Error::InvalidParameter {
                    name: format!("alpha[{}]", i0 + 1),
                    field: Field::entry("alpha", i0 + 1),
                    value: a,
                    reason: "must be finite and > 0",
                });
            }
        }
        for (i0, p) in ppf.iter().enumerate() {
            let r0 = p.value(0.0);
            if !(r0.is_finite() && r0 > 0.0) {
                return Err(Error::InvalidParameter {
                    name: format!("rho[{}](0)", i0 + 1),
                    field: Field::entry("rho", i0 + 1),
                    value: r0,
                    reason: "a PPF must be finite and > 0",
                });
            }
        }
        let first_same =
            std::array::from_fn(|i| (0..i).find(|&j| ppf[j].same_as(&ppf[i])).unwrap_or(i));
        Ok(Self {
            alpha,
            ppf,
            first_same,
        })
    }

    /// `rho_i(t)` of every component, each distinct PPF evaluated once (the same values as
    /// `ppf(i).value(t)`, bit for bit). Unchecked, as [`Funnel::bound`].
    #[inline]
    pub fn rhos(&self, t: f64) -> [f64; N] {
        let mut rho = [0.0; N];
        for i0 in 0..N {
            let j = self.first_same[i0];
            rho[i0] = if j < i0 {
                rho[j]
            } else {
                self.ppf[i0].value(t)
            };
        }
        rho
    }

    /// Builds a funnel whose components all share one PPF.
    ///
    /// # Errors
    /// As [`Funnel::new`].
    pub fn uniform(alpha: [f64; N], ppf: P) -> Result<Self> {
        Self::new(alpha, std::array::from_fn(|_| ppf.clone()))
    }

    /// The widths `alpha_i`.
    pub fn alpha(&self) -> &[f64; N] {
        &self.alpha
    }

    /// The PPF of component `i0` (**0-based**).
    ///
    /// # Panics
    /// If `i0 >= N`, as slice indexing does (a programming error, not a data error).
    pub fn ppf(&self, i0: usize) -> &P {
        &self.ppf[i0]
    }

    /// All PPFs, in component order.
    pub fn ppfs(&self) -> &[P; N] {
        &self.ppf
    }

    /// The bound `alpha_i rho_i(t)` of component `i0` (**0-based**), unit of the signal;
    /// `t` in seconds. Unchecked: a faulty user PPF shows here as it is.
    ///
    /// # Panics
    /// If `i0 >= N`, as slice indexing does.
    pub fn bound(&self, i0: usize, t: f64) -> f64 {
        self.alpha[i0] * self.ppf[i0].value(t)
    }

    /// All bounds `alpha_i rho_i(t)` (unchecked, see [`Funnel::bound`]).
    pub fn bounds(&self, t: f64) -> SVector<f64, N> {
        let rho = self.rhos(t);
        SVector::from_fn(|i0, _| self.alpha[i0] * rho[i0])
    }

    /// Normalised coordinates `zeta_i = s_i / rho_i(t)` (dimensionless; the funnel is
    /// `|zeta_i| < alpha_i`). Unchecked: non-finite inputs propagate.
    pub fn zeta(&self, s: &SVector<f64, N>, t: f64) -> SVector<f64, N> {
        let rho = self.rhos(t);
        SVector::from_fn(|i0, _| s[i0] / rho[i0])
    }

    /// Ratios `|s_i| / (alpha_i rho_i(t))`; the signal is inside iff every ratio is `< 1`.
    /// Unchecked: non-finite inputs propagate.
    pub fn ratios(&self, s: &SVector<f64, N>, t: f64) -> SVector<f64, N> {
        let rho = self.rhos(t);
        SVector::from_fn(|i0, _| s[i0].abs() / (self.alpha[i0] * rho[i0]))
    }

    /// `true` iff `|s_i| < alpha_i rho_i(t)` for every `i`, with finite `s`, `t` and bounds.
    pub fn contains(&self, s: &SVector<f64, N>, t: f64) -> bool {
        self.check(s, t).is_ok()
    }

    /// The membership test with its reason.
    ///
    /// # Errors
    /// [`Error::NonFinite`] (`t`, or `s` with the 1-based component),
    /// [`Error::InvalidPpfValue`] if a bound is not finite and positive, or
    /// [`Error::BarrierViolated`] for the **first** component with `|s_i| >= alpha_i rho_i(t)`.
    pub fn check(&self, s: &SVector<f64, N>, t: f64) -> Result<()> {
        self.check_role(s, t, Role::Signal).map(|_| ())
    }

    /// Validated bounds at `t`: `t` finite, each `rho_i(t)` and `alpha_i rho_i(t)` finite and
    /// positive.
    pub(crate) fn checked_bounds(&self, t: f64) -> Result<[f64; N]> {
        finite_time(t)?;
        let mut b = [0.0; N];
        let rhos = self.rhos(t);
        for (i0, bi) in b.iter_mut().enumerate() {
            let rho = rhos[i0];
            let bound = self.alpha[i0] * rho;
            if !(rho.is_finite() && rho > 0.0) {
                return Err(Error::InvalidPpfValue {
                    index: i0 + 1,
                    time: t,
                    value: rho,
                });
            }
            if !(bound.is_finite() && bound > 0.0) {
                return Err(Error::InvalidPpfValue {
                    index: i0 + 1,
                    time: t,
                    value: bound,
                });
            }
            *bi = bound;
        }
        Ok(b)
    }

    /// Full check of `s` against the funnel at `t`; returns the validated bounds.
    pub(crate) fn check_role(&self, s: &SVector<f64, N>, t: f64, role: Role) -> Result<[f64; N]> {
        finite_time(t)?;
        finite_vector(role.name(), s, t)?;
        let b = self.checked_bounds(t)?;
        for i0 in 0..N {
            if s[i0].abs() >= b[i0] {
                return Err(role.violation(i0 + 1, t, s[i0], b[i0]));
            }
        }
        Ok(b)
    }
}
