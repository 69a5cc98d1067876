//! Prescribed performance functions: the [`Ppf`] trait and its two built-in shapes.

use serde::{Deserialize, Serialize};

use crate::{Error, Field, Result};

/// A prescribed performance function (paper, Definition 1): smooth, positive, non-increasing,
/// with a positive limit `rho_inf`.
///
/// `rho` has the unit of the signal it bounds once multiplied by `alpha` (the paper's PPFs are
/// in radians and multiplied by dimensionless `alpha`). Implement it to bring another shape;
/// the crate never trusts an implementation blindly: a non-finite or non-positive value is
/// reported as [`Error::InvalidPpfValue`] wherever a bound is needed.
///
/// ```
/// use ppf::Ppf;
/// /// rho(t) = 1 / (1 + t) + 0.1, a hyperbolic funnel.
/// #[derive(Clone)]
/// struct Hyperbolic;
/// impl Ppf for Hyperbolic {
///     fn value(&self, t: f64) -> f64 { 1.0 / (1.0 + t) + 0.1 }
///     fn derivative(&self, t: f64) -> f64 { -1.0 / ((1.0 + t) * (1.0 + t)) }
/// }
/// let f = ppf::Funnel::uniform([0.5; 2], Hyperbolic)?;
/// assert!((f.bound(0, 0.0) - 0.55).abs() <= 1e-15);
/// # Ok::<(), ppf::Error>(())
/// ```
pub trait Ppf {
    /// `rho(t)`, `t` in seconds (`t >= 0` is the domain of Definition 1).
    fn value(&self, t: f64) -> f64;
    /// `d rho / dt` at `t` (unit of `rho` per second).
    fn derivative(&self, t: f64) -> f64;
    /// `true` when `other` is the same function (`value` and `derivative` equal to the bit at
    /// every `t`): a [`crate::Funnel`] then evaluates it once per time for every component
    /// that shares it. The default, `false`, is always correct; the built-in shapes compare
    /// their parameters.
    fn same_as(&self, other: &Self) -> bool
    where
        Self: Sized,
    {
        let _ = other;
        false
    }
}

impl<P: Ppf + ?Sized> Ppf for &P {
    fn value(&self, t: f64) -> f64 {
        (**self).value(t)
    }
    fn derivative(&self, t: f64) -> f64 {
        (**self).derivative(t)
    }
}

fn finite(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(Error::InvalidParameter {
            name: name.to_owned(),
            field: Field::key(name),
            value,
            reason: "must be finite",
        })
    }
}

/// `rho(t) = (rho_0 - rho_inf) exp(-l t) + rho_inf` (paper eq. (2)), with
/// `rho_0 > rho_inf > 0` and `l > 0`; validated on construction (and on deserialisation).
///
/// ```
/// use ppf::{ExponentialPpf, Ppf};
/// let rho = ExponentialPpf::new(1.0, 0.1, 0.5)?;
/// assert!((rho.value(0.0) - 1.0).abs() <= 1e-15);
/// assert!((rho.derivative(0.0) + 0.45).abs() <= 1e-15);
/// assert!(ExponentialPpf::new(0.1, 1.0, 0.5).is_err()); // rho_0 <= rho_inf
/// # Ok::<(), ppf::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ExponentialRaw", deny_unknown_fields)]
pub struct ExponentialPpf {
    rho_0: f64,
    rho_inf: f64,
    l: f64,
}

/// Unvalidated serde image of [`ExponentialPpf`].
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ExponentialRaw {
    rho_0: f64,
    rho_inf: f64,
    l: f64,
}

impl TryFrom<ExponentialRaw> for ExponentialPpf {
    type Error = Error;
    fn try_from(r: ExponentialRaw) -> Result<Self> {
        Self::new(r.rho_0, r.rho_inf, r.l)
    }
}

impl ExponentialPpf {
    /// Validates and builds `rho(t) = (rho_0 - rho_inf) exp(-l t) + rho_inf`.
    ///
    /// `rho_0 = rho(0)` and `rho_inf = lim rho` in the unit of `rho`; `l` in 1/s.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `rho_0`, `rho_inf` or `l` if a value is not finite,
    /// `rho_inf <= 0`, `rho_0 <= rho_inf` or `l <= 0`.
    pub fn new(rho_0: f64, rho_inf: f64, l: f64) -> Result<Self> {
        let rho_0 = finite("rho_0", rho_0)?;
        let rho_inf = finite("rho_inf", rho_inf)?;
        let l = finite("l", l)?;
        if rho_inf <= 0.0 {
            return Err(Error::InvalidParameter {
                name: "rho_inf".into(),
                field: Field::key("rho_inf"),
                value: rho_inf,
                reason: "must be > 0",
            });
        }
        if rho_0 <= rho_inf {
            return Err(Error::InvalidParameter {
                name: "rho_0".into(),
                field: Field::key("rho_0"),
                value: rho_0,
                reason: "must be > rho_inf",
            });
        }
        if l <= 0.0 {
            return Err(Error::InvalidParameter {
                name: "l".into(),
                field: Field::key("l"),
                value: l,
                reason: "must be > 0",
            });
        }
        Ok(Self { rho_0, rho_inf, l })
    }

    /// The paper's PPF (eq. "PF sim", §5): `rho_0 = 60π/180`, `rho_inf = 3π/180` (rad),
    /// `l = 0.1` 1/s.
    pub fn paper() -> Self {
        Self {
            rho_0: 60.0 * std::f64::consts::PI / 180.0,
            rho_inf: 3.0 * std::f64::consts::PI / 180.0,
            l: 0.1,
        }
    }

    /// `rho(0)`.
    pub fn rho_0(&self) -> f64 {
        self.rho_0
    }

    /// `lim_{t→∞} rho(t)`.
    pub fn rho_inf(&self) -> f64 {
        self.rho_inf
    }

    /// Decay rate `l` (1/s).
    pub fn l(&self) -> f64 {
        self.l
    }
}

impl Ppf for ExponentialPpf {
    fn value(&self, t: f64) -> f64 {
        (self.rho_0 - self.rho_inf) * (-self.l * t).exp() + self.rho_inf
    }
    fn derivative(&self, t: f64) -> f64 {
        -self.l * (self.rho_0 - self.rho_inf) * (-self.l * t).exp()
    }
    fn same_as(&self, other: &Self) -> bool {
        [self.rho_0, self.rho_inf, self.l].map(f64::to_bits)
            == [other.rho_0, other.rho_inf, other.l].map(f64::to_bits)
    }
}

/// Constant `rho(t) = rho > 0`: the loose reference barrier of SPEC \[R2\]
/// (default `rho_r = rho_0`). Validated on construction (and on deserialisation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ConstantRaw", deny_unknown_fields)]
pub struct ConstantPpf {
    rho: f64,
}

/// Unvalidated serde image of [`ConstantPpf`].
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ConstantRaw {
    rho: f64,
}

impl TryFrom<ConstantRaw> for ConstantPpf {
    type Error = Error;
    fn try_from(r: ConstantRaw) -> Result<Self> {
        Self::new(r.rho)
    }
}

impl ConstantPpf {
    /// Validates and builds `rho(t) = rho` (unit of `rho`).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] named `rho` if `rho` is not finite or `rho <= 0`.
    pub fn new(rho: f64) -> Result<Self> {
        let rho = finite("rho", rho)?;
        if rho <= 0.0 {
            return Err(Error::InvalidParameter {
                name: "rho".into(),
                field: Field::key("rho"),
                value: rho,
                reason: "must be > 0",
            });
        }
        Ok(Self { rho })
    }

    /// The constant value.
    pub fn rho(&self) -> f64 {
        self.rho
    }
}

impl Ppf for ConstantPpf {
    fn value(&self, _t: f64) -> f64 {
        self.rho
    }
    fn derivative(&self, _t: f64) -> f64 {
        0.0
    }
    fn same_as(&self, other: &Self) -> bool {
        self.rho.to_bits() == other.rho.to_bits()
    }
}

/// A PPF chosen at run time (settings files); [`PpfSpec::build`] validates it into an
/// [`AnyPpf`].
///
/// Serialised with a `kind` tag, e.g. `{"kind": "exponential", "rho_0": 1.0, "rho_inf": 0.05,
/// "l": 0.1}` or `{"kind": "constant", "rho": 1.0}`.
/// ```
/// let spec = ppf::PpfSpec::Exponential { rho_0: 1.0, rho_inf: 0.05, l: 0.1 };
/// assert!(spec.build().is_ok());
/// assert!(ppf::PpfSpec::Constant { rho: -1.0 }.build().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PpfSpec {
    /// See [`ExponentialPpf`].
    Exponential {
        /// `rho(0)` (unit of `rho`).
        rho_0: f64,
        /// `lim rho` (unit of `rho`).
        rho_inf: f64,
        /// Decay rate (1/s).
        l: f64,
    },
    /// See [`ConstantPpf`].
    Constant {
        /// The constant value (unit of `rho`).
        rho: f64,
    },
}

impl PpfSpec {
    /// Validates the specification.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] as [`ExponentialPpf::new`] / [`ConstantPpf::new`].
    pub fn build(&self) -> Result<AnyPpf> {
        match *self {
            PpfSpec::Exponential { rho_0, rho_inf, l } => {
                ExponentialPpf::new(rho_0, rho_inf, l).map(AnyPpf::Exponential)
            }
            PpfSpec::Constant { rho } => ConstantPpf::new(rho).map(AnyPpf::Constant),
        }
    }
}

impl From<AnyPpf> for PpfSpec {
    fn from(p: AnyPpf) -> Self {
        match p {
            AnyPpf::Exponential(e) => PpfSpec::Exponential {
                rho_0: e.rho_0,
                rho_inf: e.rho_inf,
                l: e.l,
            },
            AnyPpf::Constant(c) => PpfSpec::Constant { rho: c.rho },
        }
    }
}

impl TryFrom<PpfSpec> for AnyPpf {
    type Error = Error;
    fn try_from(spec: PpfSpec) -> Result<Self> {
        spec.build()
    }
}

/// A validated PPF of either built-in shape.
///
/// Serialises as its [`PpfSpec`]; deserialising validates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(into = "PpfSpec", try_from = "PpfSpec")]
pub enum AnyPpf {
    /// Exponential.
    Exponential(ExponentialPpf),
    /// Constant.
    Constant(ConstantPpf),
}

impl From<ExponentialPpf> for AnyPpf {
    fn from(p: ExponentialPpf) -> Self {
        AnyPpf::Exponential(p)
    }
}

impl From<ConstantPpf> for AnyPpf {
    fn from(p: ConstantPpf) -> Self {
        AnyPpf::Constant(p)
    }
}

impl Ppf for AnyPpf {
    fn value(&self, t: f64) -> f64 {
        match self {
            AnyPpf::Exponential(p) => p.value(t),
            AnyPpf::Constant(p) => p.value(t),
        }
    }
    fn derivative(&self, t: f64) -> f64 {
        match self {
            AnyPpf::Exponential(p) => p.derivative(t),
            AnyPpf::Constant(p) => p.derivative(t),
        }
    }
    fn same_as(&self, other: &Self) -> bool {
        match (self, other) {
            (AnyPpf::Exponential(a), AnyPpf::Exponential(b)) => a.same_as(b),
            (AnyPpf::Constant(a), AnyPpf::Constant(b)) => a.same_as(b),
            _ => false,
        }
    }
}
