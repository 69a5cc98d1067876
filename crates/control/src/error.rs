//! The crate's error type: its own failures, and those of `ppf`, `dynamics` and `critic`.

pub use critic::Field;

/// Errors of the `control` crate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Sizes of two objects do not agree (e.g. `D != 2 N`, a settings vector of the wrong length).
    #[error("dimension mismatch for `{what}`: expected {expected}, got {got}")]
    DimensionMismatch {
        /// What was checked, as the message shows it.
        what: String,
        /// The setting whose length is wrong, in typed form, when it is one (`None` for an
        /// argument or an internal size).
        field: Option<Field>,
        /// Expected size.
        expected: usize,
        /// Given size.
        got: usize,
    },
    /// A setting is out of its domain.
    #[error("invalid setting `{name}` = {value:?}: {reason}")]
    InvalidSetting {
        /// Setting name, 1-based index where it applies (`r[2]`, `record_period`), as the
        /// message shows it.
        name: String,
        /// The setting in typed form (key below the settings struct that was checked, and
        /// 1-based list index), `None` for a name that is not one setting (`q[1,2]`, a model
        /// parameter's description).
        field: Option<Field>,
        /// Offending value.
        value: f64,
        /// Why it is rejected.
        reason: String,
    },
    /// The running cost is undefined: a barrier is crossed (1-based `index`: `e_i` → `i`,
    /// reference `x_ri` → `N + i`).
    #[error(
        "running cost undefined at t = {time} s: component {index} = {value} reached bound {bound}"
    )]
    CostUndefined {
        /// 1-based component index (`e_i` → `i`, `x_ri` → `N + i`).
        index: usize,
        /// Time (s).
        time: f64,
        /// Signed value of the component.
        value: f64,
        /// The bound it reached.
        bound: f64,
    },
    /// A non-finite number appeared (which quantity, where).
    #[error("non-finite {what} (component {index}) at t = {time} s")]
    NonFinite {
        /// What became non-finite (`state`, `weights`, `control`, ...).
        what: String,
        /// 1-based component index (0 when not applicable).
        index: usize,
        /// Time (s).
        time: f64,
    },
    /// A funnel-based control law (the PPC baseline) is undefined: a normalised error left
    /// `(−1, 1)`, i.e. `|value| >= bound`. Without clipping or saturation there is no torque to
    /// apply.
    #[error(
        "control law undefined at t = {time} s: {what} {index} = {value} is outside its funnel ±{bound}"
    )]
    ControlUndefined {
        /// Which funnel (`position error e_q`, `velocity error e_v`).
        what: String,
        /// 1-based joint.
        index: usize,
        /// Time (s).
        time: f64,
        /// Signed value of the error.
        value: f64,
        /// The bound it reached (> 0).
        bound: f64,
    },
    /// An error of the `ppf` crate (funnels, barrier penalties, feasibility checks).
    #[error(transparent)]
    Ppf(#[from] ppf::Error),
    /// An error of the `dynamics` crate (plants, references, left inverse).
    #[error(transparent)]
    Dynamics(#[from] dynamics::Error),
    /// An error of the `critic` crate (basis, buffer, update law, CARE).
    #[error(transparent)]
    Critic(#[from] critic::Error),
}

impl From<critic::CostUndefined> for Error {
    fn from(c: critic::CostUndefined) -> Self {
        Error::CostUndefined {
            index: c.index,
            time: c.time,
            value: c.value,
            bound: c.bound,
        }
    }
}

/// Crate result alias.
pub type Result<T> = std::result::Result<T, Error>;

/// The name of a rejected setting: a field in typed form (a static key names one), or a
/// description that is not one setting.
pub(crate) enum Setting {
    /// One setting.
    Field(Field),
    /// A description (`q[1,2]`, `model parameter p1`).
    Described(String),
    /// One setting, with a longer description for the message (`r (diagonal of R)`).
    Named(Field, &'static str),
}

impl From<(Field, &'static str)> for Setting {
    fn from((field, name): (Field, &'static str)) -> Self {
        Setting::Named(field, name)
    }
}

impl Setting {
    fn split(self) -> (String, Option<Field>) {
        match self {
            Setting::Field(f) => (f.to_string(), Some(f)),
            Setting::Described(d) => (d, None),
            Setting::Named(f, name) => (name.to_string(), Some(f)),
        }
    }
}

impl From<&'static str> for Setting {
    fn from(key: &'static str) -> Self {
        Setting::Field(Field::key(key))
    }
}

impl From<Field> for Setting {
    fn from(field: Field) -> Self {
        Setting::Field(field)
    }
}

impl From<String> for Setting {
    fn from(name: String) -> Self {
        Setting::Described(name)
    }
}

/// `InvalidSetting` with a formatted reason; the message's name is the field's.
pub(crate) fn invalid(name: impl Into<Setting>, value: f64, reason: impl Into<String>) -> Error {
    let (name, field) = name.into().split();
    Error::InvalidSetting {
        name,
        field,
        value,
        reason: reason.into(),
    }
}

/// Checks that a settings vector has the expected length.
pub(crate) fn check_len(what: impl Into<Setting>, expected: usize, got: usize) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        let (what, field) = what.into().split();
        Err(Error::DimensionMismatch {
            what,
            field,
            expected,
            got,
        })
    }
}
