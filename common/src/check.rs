//! Range checks for every number the core accepts from outside: parameters, settings, wire
//! fields and config values. One error type, [`ValueError`], names the value, shows it and
//! says the rule it broke, so that a refusal reads the same wherever it comes from.
//!
//! Every check tests finiteness itself: NaN compares false both ways, so a rule written as
//! `!(x < 0.0)` would let it through.

/// A number outside its allowed range.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("`{name}` = {value}: {rule}")]
pub struct ValueError {
    /// The parameter or field, as the user writes it (e.g. `station.t_ch`).
    pub name: &'static str,
    /// What was given.
    pub value: f64,
    /// The rule it broke, e.g. [`FINITE`] or "must lie in (0, 1]".
    pub rule: &'static str,
}

/// The rule of [`finite`].
pub const FINITE: &str = "must be finite";
/// The rule of [`positive`].
pub const POSITIVE: &str = "must be finite and > 0";
/// The rule of [`non_negative`].
pub const NON_NEGATIVE: &str = "must be finite and >= 0";

/// The rule of [`loop_rate`].
pub const LOOP_RATE: &str = "must be in (0, 1000] Hz";

/// `value` when it is finite and `ok` holds; else the error naming `rule`.
pub fn require(
    name: &'static str,
    value: f64,
    ok: bool,
    rule: &'static str,
) -> Result<f64, ValueError> {
    if value.is_finite() && ok {
        Ok(value)
    } else {
        Err(ValueError { name, value, rule })
    }
}

/// `value` when it is finite.
pub fn finite(name: &'static str, value: f64) -> Result<f64, ValueError> {
    require(name, value, true, FINITE)
}

/// `value` when it is finite and > 0.
pub fn positive(name: &'static str, value: f64) -> Result<f64, ValueError> {
    require(name, value, value > 0.0, POSITIVE)
}

/// `value` when it is finite and ≥ 0.
pub fn non_negative(name: &'static str, value: f64) -> Result<f64, ValueError> {
    require(name, value, value >= 0.0, NON_NEGATIVE)
}

/// Hz, a periodic loop's rate (control, gossip, status, telemetry): in (0, 1000]. Faster is
/// beyond any robot stack's need and would only let a config starve the process.
pub fn loop_rate(name: &'static str, hz: f64) -> Result<f64, ValueError> {
    require(name, hz, hz > 0.0 && hz <= 1000.0, LOOP_RATE)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_check_refuses_nan_and_infinity() {
        for bad in [f64::NAN, -f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(finite("x", bad).is_err());
            assert!(positive("x", bad).is_err());
            assert!(non_negative("x", bad).is_err());
            assert!(require("x", bad, true, "any").is_err());
        }
    }

    #[test]
    fn the_rules_draw_their_lines_at_zero() {
        assert_eq!(positive("x", 0.5), Ok(0.5));
        assert_eq!(
            positive("x", 0.0),
            Err(ValueError {
                name: "x",
                value: 0.0,
                rule: POSITIVE
            })
        );
        assert_eq!(non_negative("x", 0.0), Ok(0.0));
        assert_eq!(
            non_negative("x", -1e-300).map_err(|e| e.rule),
            Err(NON_NEGATIVE)
        );
        assert_eq!(finite("x", -3.0), Ok(-3.0));
    }

    #[test]
    fn the_message_names_the_value_and_the_rule() {
        let e = require("kappa", 1.5, false, "must lie in (0, 1)").expect_err("out of range");
        assert_eq!(e.to_string(), "`kappa` = 1.5: must lie in (0, 1)");
    }
}
