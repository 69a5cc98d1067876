//! The log-barrier penalty `P(eta, t)` of SPEC §2 and its gradients.

use nalgebra::SVector;

use crate::funnel::{finite_time, finite_vector, Role};
use crate::{AnyPpf, Error, Field, Funnel, Ppf, Result};

/// One barrier term without its weight, and its derivative.
///
/// For `|s| < b` (checked by the caller), with `r = s / b = zeta / alpha`:
/// `phi = -ln(1 - r^2)` and `dphi/ds = 2 r / (b (1 - r^2))`.
///
/// * `|r| < 1/2`: `phi = -ln_1p(-r^2)`, exact near the origin (SPEC §2).
/// * `|r| >= 1/2`: the same quantity from the gap `g = 1 - |r| = (b - |s|) / b`, whose numerator
///   is exact there (Sterbenz), as `phi = -(ln g + ln_1p(1 - g))` (i.e. `1 - r^2 = g (2 - g)`).
///   Forming `r^2` first would round `1 - r^2` to `0` for `|s|` within an ulp of `b` and give
///   `+inf`; the gap form is finite (`phi <= ~38`) for every `|s| < b`.
#[inline]
pub(crate) fn barrier_parts(s: f64, b: f64) -> (f64, f64) {
    let a = s.abs();
    let r = s / b;
    if 2.0 * a < b {
        let u = r * r;
        (-(-u).ln_1p(), 2.0 * r / b / (1.0 - u))
    } else {
        let g = (b - a) / b;
        let one_minus_r2 = g * (2.0 - g);
        (-(g.ln() + (1.0 - g).ln_1p()), 2.0 * r / b / one_minus_r2)
    }
}

fn check_weights<const N: usize>(name: &'static str, w: &[f64; N]) -> Result<()> {
    for (i0, &v) in w.iter().enumerate() {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::InvalidParameter {
                name: format!("{name}[{}]", i0 + 1),
                field: Field::entry(name, i0 + 1),
                value: v,
                reason: "must be finite and >= 0",
            });
        }
    }
    Ok(())
}

fn finite_or_overflow(quantity: &'static str, v: f64, t: f64) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::Overflow { quantity, time: t })
    }
}

/// Barrier penalty of SPEC §2 (paper eq. (8)), the state cost of the prescribed-performance
/// problem:
///
/// ```text
/// P(e, x_r, t) = Σ_i −k_i ln_1p(−zeta_i²/alpha_i²) − h_i ln_1p(−delta_i²/beta_i²),
/// zeta_i = e_i / rho_i(t),  delta_i = x_ri / rho_ri(t).
/// ```
///
/// The error funnel gives `alpha_i`, `rho_i`; the optional reference funnel gives `beta_i`
/// (its `alpha`) and its **own** PPF `rho_ri` (SPEC \[R2\]). `k_i, h_i >= 0` are dimensionless
/// weights; `P` is dimensionless. Inside both funnels the result is finite and `>= 0`;
/// outside, an error, never NaN or ∞. `P(0, 0, t)` is exactly `+0.0`; a non-zero component
/// gives `P > 0` as long as `(zeta_i/alpha_i)²` does not underflow (`|zeta_i/alpha_i| >~
/// 1e-154`; below that the exact term is under `1e-308 k_i` and rounds to `0`).
///
/// ```
/// use nalgebra::Vector2;
/// use ppf::{BarrierPenalty, ConstantPpf, Funnel};
/// let rho = ConstantPpf::new(1.0)?;
/// let p = BarrierPenalty::new(Funnel::uniform([0.5; 2], rho)?, [1.0, 2.0])?;
/// let e = Vector2::new(0.25, 0.0); // zeta_1 / alpha_1 = 0.5
/// let v = p.value(&e, &Vector2::zeros(), 0.0)?;
/// assert!((v - (4.0f64 / 3.0).ln()).abs() <= 1e-15);
/// assert!(p.value(&Vector2::new(0.5, 0.0), &Vector2::zeros(), 0.0).is_err());
/// # Ok::<(), ppf::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct BarrierPenalty<const N: usize, P: Ppf = AnyPpf> {
    error_funnel: Funnel<N, P>,
    k: [f64; N],
    /// Reference barrier: funnel with `alpha = beta`, its own PPF `rho_r`, and weights `h`.
    reference: Option<(Funnel<N, P>, [f64; N])>,
}

impl<const N: usize, P: Ppf + Clone> BarrierPenalty<N, P> {
    /// The tracking-error part only (`h = 0`, no reference barrier).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] named `k[i]` (1-based) if a weight is negative or not finite.
    pub fn new(error_funnel: Funnel<N, P>, k: [f64; N]) -> Result<Self> {
        check_weights("k", &k)?;
        Ok(Self {
            error_funnel,
            k,
            reference: None,
        })
    }

    /// Adds (or replaces) the reference barrier: `reference_funnel` has `alpha = beta` and PPF
    /// `rho_r`; `h` are its weights.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] named `h[i]` (1-based) if a weight is negative or not finite.
    pub fn with_reference(mut self, reference_funnel: Funnel<N, P>, h: [f64; N]) -> Result<Self> {
        check_weights("h", &h)?;
        self.reference = Some((reference_funnel, h));
        Ok(self)
    }

    /// The tracking-error funnel (`alpha`, `rho`).
    pub fn error_funnel(&self) -> &Funnel<N, P> {
        &self.error_funnel
    }

    /// The reference funnel (`beta`, `rho_r`), if any.
    pub fn reference_funnel(&self) -> Option<&Funnel<N, P>> {
        self.reference.as_ref().map(|(f, _)| f)
    }

    /// The error weights `k`.
    pub fn k(&self) -> &[f64; N] {
        &self.k
    }

    /// The reference weights `h`, if there is a reference barrier.
    pub fn h(&self) -> Option<&[f64; N]> {
        self.reference.as_ref().map(|(_, h)| h)
    }

    /// `P(e, x_r, t)`: error term plus reference term. `t` in seconds.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a non-finite `t`, `e` or `x_r` (`x_r` is checked even without a
    /// reference barrier); [`Error::BarrierViolated`] / [`Error::ReferenceBarrierViolated`] for
    /// the first component on or outside its bound (the error funnel is checked first);
    /// [`Error::InvalidPpfValue`] for a faulty PPF; [`Error::Overflow`] if the sum exceeds the
    /// `f64` range.
    pub fn value(&self, e: &SVector<f64, N>, x_r: &SVector<f64, N>, t: f64) -> Result<f64> {
        finite_time(t)?;
        finite_vector("e", e, t)?;
        finite_vector("x_r", x_r, t)?;
        let v = self.error_term(e, t)? + self.reference_term(x_r, t)?;
        finite_or_overflow("penalty", v, t)
    }

    /// `Σ_i −k_i ln_1p(−zeta_i²/alpha_i²)`.
    ///
    /// # Errors
    /// As [`BarrierPenalty::value`], for `e` only.
    pub fn error_term(&self, e: &SVector<f64, N>, t: f64) -> Result<f64> {
        term(&self.error_funnel, &self.k, e, t, Role::Error)
    }

    /// `Σ_i −h_i ln_1p(−delta_i²/beta_i²)`; `0` without a reference barrier (after checking
    /// that `x_r` and `t` are finite).
    ///
    /// # Errors
    /// As [`BarrierPenalty::value`], for `x_r` only.
    pub fn reference_term(&self, x_r: &SVector<f64, N>, t: f64) -> Result<f64> {
        match &self.reference {
            Some((f, h)) => term(f, h, x_r, t, Role::Reference),
            None => {
                finite_time(t)?;
                finite_vector("x_r", x_r, t)?;
                Ok(0.0)
            }
        }
    }

    /// `∂P/∂e_i = 2 k_i e_i / (b_i² − e_i²)`, `b_i = alpha_i rho_i(t)` (unit: 1/unit of `e`).
    ///
    /// # Errors
    /// As [`BarrierPenalty::error_term`]; [`Error::Overflow`] if a component exceeds the `f64`
    /// range (possible only for a tiny bound or huge weight, right at the bound).
    pub fn gradient_e(&self, e: &SVector<f64, N>, t: f64) -> Result<SVector<f64, N>> {
        gradient(&self.error_funnel, &self.k, e, t, Role::Error)
    }

    /// `∂P/∂x_r` with `e` and `t` held fixed: `2 h_i x_ri / (c_i² − x_ri²)`,
    /// `c_i = beta_i rho_ri(t)`; zero without a reference barrier.
    ///
    /// # Errors
    /// As [`BarrierPenalty::reference_term`]; [`Error::Overflow`] as [`BarrierPenalty::gradient_e`].
    pub fn gradient_xr(&self, x_r: &SVector<f64, N>, t: f64) -> Result<SVector<f64, N>> {
        match &self.reference {
            Some((f, h)) => gradient(f, h, x_r, t, Role::Reference),
            None => {
                finite_time(t)?;
                finite_vector("x_r", x_r, t)?;
                Ok(SVector::zeros())
            }
        }
    }
}

fn term<const N: usize, P: Ppf + Clone>(
    funnel: &Funnel<N, P>,
    w: &[f64; N],
    s: &SVector<f64, N>,
    t: f64,
    role: Role,
) -> Result<f64> {
    let b = funnel.check_role(s, t, role)?;
    let mut sum = 0.0;
    for i0 in 0..N {
        sum += w[i0] * barrier_parts(s[i0], b[i0]).0;
    }
    finite_or_overflow("penalty", sum, t)
}

fn gradient<const N: usize, P: Ppf + Clone>(
    funnel: &Funnel<N, P>,
    w: &[f64; N],
    s: &SVector<f64, N>,
    t: f64,
    role: Role,
) -> Result<SVector<f64, N>> {
    let b = funnel.check_role(s, t, role)?;
    let mut g = SVector::zeros();
    for i0 in 0..N {
        g[i0] = finite_or_overflow("gradient", w[i0] * barrier_parts(s[i0], b[i0]).1, t)?;
    }
    Ok(g)
}
