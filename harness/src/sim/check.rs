//! The numeric checks every configuration table makes of its fields, and the one error shape of
//! the configuration layers ([`FieldError`]: field, expected, found). Each check says, when a
//! value fails, what was expected, in the words the error messages use; the caller names the
//! field.

/// A configuration value that is not what its field takes: the error of every table the
/// simulator and the environment read (robot, control, episode, obstacles, sensor head). The
/// scenario layer adds the file and the line (`ScenarioError`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: expected {expected}, found {found}")]
pub struct FieldError {
    /// Dotted field path, e.g. `workspace.min_m[0]` or `sensor_head.rings[1].count`.
    pub field: String,
    /// What was expected.
    pub expected: String,
    /// What was found.
    pub found: String,
}

impl FieldError {
    /// The error of `field`.
    pub fn new(
        field: impl Into<String>,
        expected: impl Into<String>,
        found: impl ToString,
    ) -> Self {
        Self {
            field: field.into(),
            expected: expected.into(),
            found: found.to_string(),
        }
    }
}

/// A positive finite number.
pub fn positive(v: f64) -> Result<(), &'static str> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err("a positive finite number")
    }
}

/// A non-negative finite number.
pub fn non_negative(v: f64) -> Result<(), &'static str> {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err("a non-negative finite number")
    }
}

/// A probability in [0, 1].
pub fn probability(v: f64) -> Result<(), &'static str> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err("a probability in [0, 1]")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_checks_take_their_ranges_and_refuse_nan_and_infinity() {
        assert!(
            positive(1e-9).is_ok() && positive(0.0).is_err() && positive(f64::INFINITY).is_err()
        );
        assert!(non_negative(0.0).is_ok() && non_negative(-1e-9).is_err());
        assert!(non_negative(f64::NAN).is_err());
        assert!(probability(0.0).is_ok() && probability(1.0).is_ok());
        assert!(probability(1.5).is_err() && probability(f64::NAN).is_err());
    }
}
