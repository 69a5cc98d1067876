//! Parameters addressed by name, for scenario files and Monte Carlo spreads (SPEC §16).

use crate::error::{Error, Result};

/// A plant description whose scalar parameters are addressed by name.
///
/// Names follow the scenario files' addressing form (SPEC §16): a top-level field by its key
/// (`mass`, `g`), an entry of a list by its 1-based index (`links.2.mass`, `inertia.3`,
/// `A.1.2` for row 1, column 2). [`parameter_names`](Self::parameter_names) and
/// [`parameter_values`](Self::parameter_values) list the same parameters in the same order;
/// [`with_parameter_values`](Self::with_parameter_values) is their inverse. Implemented by the
/// plain parameter structs (checked afterwards by their `validate`) and by [`crate::LinearSystem`]
/// (checked at once).
pub trait NamedParameters: Sized {
    /// Every parameter's name, in a fixed order.
    fn parameter_names(&self) -> Vec<String>;

    /// Every parameter's value, in the order of [`parameter_names`](Self::parameter_names).
    fn parameter_values(&self) -> Vec<f64>;

    /// The same description with `values` in the order of
    /// [`parameter_names`](Self::parameter_names).
    ///
    /// # Errors
    /// [`Error::ParameterCount`] when `values` does not have one entry per parameter; an
    /// implementation that validates on construction also returns its validation error.
    fn with_parameter_values(&self, values: &[f64]) -> Result<Self>;

    /// The value of the parameter `name`, `None` if there is none of that name.
    fn parameter(&self, name: &str) -> Option<f64> {
        let names = self.parameter_names();
        let i0 = names.iter().position(|n| n == name)?;
        self.parameter_values().get(i0).copied()
    }

    /// The same description with the parameter `name` set to `value`.
    ///
    /// # Errors
    /// [`Error::UnknownParameter`] (with the known names) when there is no parameter `name`;
    /// otherwise as [`with_parameter_values`](Self::with_parameter_values).
    fn with_parameter(&self, name: &str, value: f64) -> Result<Self> {
        let names = self.parameter_names();
        let Some(i0) = names.iter().position(|n| n == name) else {
            return Err(Error::UnknownParameter {
                name: name.into(),
                known: names.join(", "),
            });
        };
        let mut values = self.parameter_values();
        values[i0] = value;
        self.with_parameter_values(&values)
    }
}

/// [`Error::ParameterCount`] unless `values` has `expected` entries.
pub(crate) fn check_count(values: &[f64], expected: usize) -> Result<()> {
    if values.len() == expected {
        Ok(())
    } else {
        Err(Error::ParameterCount {
            what: "parameter values".into(),
            expected,
            got: values.len(),
        })
    }
}

/// The first of `checks` that fails, as [`Error::InvalidParameter`]: each is `(name, value,
/// positive)`; a value must be finite and positive (`positive`) or non-negative.
pub(crate) fn check_signs(checks: &[(String, f64, bool)]) -> Result<()> {
    for (name, value, positive) in checks {
        let value = *value;
        let reason = if !value.is_finite() {
            Some("must be finite")
        } else if *positive && value <= 0.0 {
            Some("must be positive")
        } else if !*positive && value < 0.0 {
            Some("must be non-negative")
        } else {
            None
        };
        if let Some(reason) = reason {
            return Err(Error::InvalidParameter {
                name: name.clone(),
                value,
                reason,
            });
        }
    }
    Ok(())
}

impl NamedParameters for crate::ManipulatorParams {
    /// [`crate::MANIPULATOR_PARAMETER_NAMES`]: `p1, p2, p3, fd1, fd2, fs1, fs2`.
    fn parameter_names(&self) -> Vec<String> {
        crate::MANIPULATOR_PARAMETER_NAMES
            .iter()
            .map(|s| (*s).into())
            .collect()
    }

    fn parameter_values(&self) -> Vec<f64> {
        self.to_vector().iter().copied().collect()
    }

    /// Not validated (call [`crate::ManipulatorParams::validate`]).
    fn with_parameter_values(&self, values: &[f64]) -> Result<Self> {
        check_count(values, 7)?;
        Ok(Self::from_vector(
            &nalgebra::SVector::<f64, 7>::from_column_slice(values),
        ))
    }
}
