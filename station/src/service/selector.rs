//! What-if selectors of the capacity queryable: `station/<station>/capacity?robots=8;delta_t=120`.
//!
//! Parameters (all optional, separated by `;` as Zenoh does, `&` accepted too):
//!
//! | name | type | meaning |
//! |---|---|---|
//! | `robots` | integer ≥ 1 | `N` instead of the robots the station sees |
//! | `delta_t` | s, > 0 | separation instead of the configured `δ_t` |
//! | `t_ch` | s, ≥ 0 | charging time instead of the configured `T_ch` |
//! | `v0`, `k_b`, `k_e`, `v_lb` | V, V, 1/s, V | a homogeneous battery instead of the advertised ones |
//!
//! Unknown names, repeated names, missing `=` and unparsable numbers are refused with a
//! [`SelectorError`] naming the parameter; range checks are left to the capacity module, whose
//! errors name the parameter too.

use homeward_common::battery::DischargeOverrides;

/// Why a selector was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SelectorError {
    #[error(
        "unknown selector parameter `{name}`; known: robots, delta_t, t_ch, v0, k_b, k_e, v_lb"
    )]
    Unknown { name: String },
    #[error("selector parameter `{name}` given more than once")]
    Repeated { name: String },
    #[error("selector parameter `{name}` needs a value (`{name}=…`)")]
    MissingValue { name: String },
    #[error("selector parameter `{name}`: `{value}` is not {expected}")]
    BadValue {
        name: String,
        value: String,
        expected: &'static str,
    },
}

/// The overrides of one capacity query; `None` keeps the station's current value.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WhatIf {
    /// Number of robots `N`.
    pub robots: Option<u64>,
    /// s, separation `δ_t`.
    pub delta_t: Option<f64>,
    /// s, charging time `T_ch`.
    pub t_ch: Option<f64>,
    /// The battery parameters given (`v0`, `k_b`, `k_e`, `v_lb`).
    pub battery: DischargeOverrides,
}

impl WhatIf {
    /// No override at all: the answer is for the current fleet.
    pub fn is_current(&self) -> bool {
        *self == Self::default()
    }

    /// Some battery parameter is overridden (the fleet is then treated as homogeneous).
    pub fn overrides_battery(&self) -> bool {
        !self.battery.is_empty()
    }
}

fn set<T>(slot: &mut Option<T>, name: &str, v: T) -> Result<(), SelectorError> {
    if slot.is_some() {
        return Err(SelectorError::Repeated { name: name.into() });
    }
    *slot = Some(v);
    Ok(())
}

fn float(name: &str, value: &str) -> Result<f64, SelectorError> {
    value
        .trim()
        .parse::<f64>()
        .map_err(|_| SelectorError::BadValue {
            name: name.into(),
            value: value.into(),
            expected: "a number",
        })
}

/// Parses the parameters part of a selector (what follows `?`), e.g. `robots=8;delta_t=120`.
/// An empty string is the current fleet.
pub fn parse(parameters: &str) -> Result<WhatIf, SelectorError> {
    let mut w = WhatIf::default();
    for pair in parameters
        .split([';', '&'])
        .filter(|p| !p.trim().is_empty())
    {
        let Some((name, value)) = pair.split_once('=') else {
            return Err(SelectorError::MissingValue {
                name: pair.trim().into(),
            });
        };
        let name = name.trim();
        if value.trim().is_empty() {
            return Err(SelectorError::MissingValue { name: name.into() });
        }
        match name {
            "robots" => {
                let n = value
                    .trim()
                    .parse::<u64>()
                    .map_err(|_| SelectorError::BadValue {
                        name: name.into(),
                        value: value.into(),
                        expected: "a whole number of robots",
                    })?;
                set(&mut w.robots, name, n)?;
            }
            "delta_t" => set(&mut w.delta_t, name, float(name, value)?)?,
            "t_ch" => set(&mut w.t_ch, name, float(name, value)?)?,
            "v0" => set(&mut w.battery.v0, name, float(name, value)?)?,
            "k_b" => set(&mut w.battery.k_b, name, float(name, value)?)?,
            "k_e" => set(&mut w.battery.k_e, name, float(name, value)?)?,
            "v_lb" => set(&mut w.battery.v_lb, name, float(name, value)?)?,
            _ => return Err(SelectorError::Unknown { name: name.into() }),
        }
    }
    Ok(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selector_parses_the_documented_forms() {
        assert!(parse("").expect("empty").is_current());
        let w = parse("robots=8;delta_t=120").expect("valid");
        assert_eq!(w.robots, Some(8));
        assert_eq!(w.delta_t, Some(120.0));
        assert!(!w.overrides_battery());
        let w = parse("t_ch=65&k_e=0.00195;").expect("valid");
        assert_eq!((w.t_ch, w.battery.k_e), (Some(65.0), Some(0.00195)));
        assert!(w.overrides_battery());
        let w = parse(" v0 = 8.1 ; v_lb=7.2;k_b=1.1911").expect("valid");
        let b = w.battery;
        assert_eq!((b.v0, b.v_lb, b.k_b), (Some(8.1), Some(7.2), Some(1.1911)));
    }

    #[test]
    fn selector_refuses_bad_input_naming_the_parameter() {
        assert_eq!(
            parse("robots=8;colour=red"),
            Err(SelectorError::Unknown {
                name: "colour".into()
            })
        );
        assert!(matches!(
            parse("robots=eight"),
            Err(SelectorError::BadValue { name, .. }) if name == "robots"
        ));
        assert!(matches!(
            parse("robots=-1"),
            Err(SelectorError::BadValue { .. })
        ));
        assert!(matches!(
            parse("delta_t=fast"),
            Err(SelectorError::BadValue { name, .. }) if name == "delta_t"
        ));
        assert_eq!(
            parse("robots=1;robots=2"),
            Err(SelectorError::Repeated {
                name: "robots".into()
            })
        );
        assert_eq!(
            parse("robots"),
            Err(SelectorError::MissingValue {
                name: "robots".into()
            })
        );
        assert_eq!(
            parse("t_ch="),
            Err(SelectorError::MissingValue {
                name: "t_ch".into()
            })
        );
        let msg = parse("x=1").expect_err("unknown").to_string();
        assert!(msg.contains("`x`") && msg.contains("delta_t"), "{msg}");
        // NaN parses as a number; the capacity module refuses it by name.
        assert!(parse("delta_t=NaN")
            .expect("number")
            .delta_t
            .is_some_and(f64::is_nan));
    }
}
