//! The differential drive's settings a scenario (or the simulated robot's config) may change;
//! everything else is Table A.1 and Table A.2.

use serde::{Deserialize, Serialize};

use super::battery::TwoCapacitorParams;
use super::motor::{DriveParams, CHOSEN_INDUCTANCE, CHOSEN_K_P, CHOSEN_VISCOUS_FRICTION};
use super::DriveError;
use homeward_common::cbf::DrainBound;
use homeward_common::check::{non_negative, positive};
use homeward_common::power::UnicyclePower;

/// rad/s, the turn rate up to which [`DriveSettings::steady_power_surface`] is taken as valid:
/// the maze's handle map's turn limit.
pub const DRIVE_SURFACE_OMEGA_MAX: f64 = 2.5;

/// s, how long [`DriveSettings::drain_bound`] allows the body to take to follow a new
/// command: about twice the wheel loop's turning time constant (0.48 s with the chosen `K_p`).
pub const DRAIN_RESPONSE_TIME: f64 = 1.0;

/// `[body] kinematics = { type = "differential_drive", handle = ℓ, plant = { … } }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveSettings {
    /// Both of Table A.2's capacitances times this: a smaller (or larger) pack of the same
    /// cells. Default 1 (820 F + 40.74 F, which drains some 400 times slower than the chapter-5
    /// model at the coverage mission's speeds).
    pub capacity_scale: f64,
    /// A, current the battery delivers besides the motors (the robot's electronics). (A.6)
    /// has none; default 0.
    pub idle_current: f64,
    /// N·m·s/rad, the wheels' viscous friction `ν`. Default 0.05.
    pub viscous: f64,
    /// V·s/rad, the wheel-speed gain `K_p` of (A.4). Default 40.
    pub k_p: f64,
    /// H, the armature inductance `L`. Default 0.01; the integration step follows `L/R`.
    pub inductance: f64,
    /// A, the motor drivers' current limit `I_max` of (A.10): each wheel's driver holds
    /// `|I_k| ≤ I_max/√2` by lowering its armature voltage. Unset (default, as (A.4)): none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub current_limit: Option<f64>,
}

impl Default for DriveSettings {
    fn default() -> Self {
        Self::APPENDIX_A
    }
}

impl DriveSettings {
    /// Table A.1/A.2 with the chosen `ν`, `K_p`, `L` (docs/drive.md).
    pub const APPENDIX_A: Self = Self {
        capacity_scale: 1.0,
        idle_current: 0.0,
        viscous: CHOSEN_VISCOUS_FRICTION,
        k_p: CHOSEN_K_P,
        inductance: CHOSEN_INDUCTANCE,
        current_limit: None,
    };

    /// Table A.1 with these settings.
    pub fn params(&self) -> DriveParams {
        DriveParams {
            viscous: self.viscous,
            k_p: self.k_p,
            inductance: self.inductance,
            ..DriveParams::APPENDIX_A
        }
    }

    /// Table A.2 with its capacitances scaled.
    pub fn battery(&self) -> TwoCapacitorParams {
        let a2 = TwoCapacitorParams::TABLE_A2;
        TwoCapacitorParams {
            c_c: a2.c_c * self.capacity_scale,
            c_b: a2.c_b * self.capacity_scale,
            ..a2
        }
    }

    /// The power surface (6.51) of this plant in steady motion from a full pack at `v0` (V),
    /// for a filter that models it: the battery pays `V_o I_t` (A.6), and in steady motion each
    /// motor draws `ν η/K_t` (A.9) at the drooped wheel speed. So `m0 = V0 I_idle`,
    /// `m1 = 2 ν V0 droop/(K_t r)` per m/s and `m'_u1 = ν V0 droop/(c K_t)` per rad/s; the
    /// plant has no quadratic term. Lemma 12 needs `m2 ≥ m0/u_max²` for a stable return, so
    /// `m2` is set there (`√(m0/m2) = u_max`), which over-prices every speed below `u_max`:
    /// conservative. Accelerations, the weave after a turn and the terminal sag are not in it.
    pub fn steady_power_surface(&self, v0: f64, u_max: f64) -> Result<UnicyclePower, DriveError> {
        positive(
            "plant.idle_current (a steady surface needs m0 > 0)",
            self.idle_current,
        )?;
        positive("v0", v0)?;
        positive("u_max", u_max)?;
        let p = self.params();
        let m0 = v0 * self.idle_current;
        Ok(UnicyclePower {
            m0,
            m1: 2.0 * p.viscous * v0 * p.droop() / (p.k_t * p.wheel_radius()),
            m2: m0 / (u_max * u_max),
            mw1: p.viscous * v0 * p.droop() / (p.c * p.k_t),
            mw2: 0.0,
            omega_max: DRIVE_SURFACE_OMEGA_MAX,
        })
    }

    /// The drain bound an agent on this plant may use (`None` without a current limit): the
    /// pack delivers at most `I_t = √2 I_max + I_idle`, so its dominant mode falls at most at
    /// `I_t/(C_b + C_c)` ((A.16)–(A.17)); `sag` keeps the terminal sag `|D_v| I_t` and the
    /// drain over [`DRAIN_RESPONSE_TIME`] while the body turns to the command, in which the
    /// robot may still move away from the station at `u_max` instead of closing at `v_r`.
    pub fn drain_bound(&self, u_max: f64, v_r: f64) -> Option<DrainBound> {
        let b = self.battery();
        let i_t = std::f64::consts::SQRT_2 * self.current_limit? + self.idle_current;
        let rate = i_t / (b.c_b + b.c_c);
        let response = rate * (1.0 + u_max / v_r) * DRAIN_RESPONSE_TIME;
        Some(DrainBound {
            rate,
            sag: -b.d_v() * i_t + response,
        })
    }

    /// Every setting in range, naming the bad one.
    pub fn validate(&self) -> Result<(), DriveError> {
        positive("plant.capacity_scale", self.capacity_scale)?;
        non_negative("plant.idle_current", self.idle_current)?;
        positive("plant.viscous", self.viscous)?;
        positive("plant.k_p", self.k_p)?;
        positive("plant.inductance", self.inductance)?;
        if let Some(i) = self.current_limit {
            positive("plant.current_limit", i)?;
        }
        self.params().validate()?;
        self.battery().validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_the_appendix_plant() {
        let d = DriveSettings::default();
        assert_eq!(d.params(), DriveParams::APPENDIX_A);
        assert_eq!(d.battery(), TwoCapacitorParams::TABLE_A2);
        assert!(d.validate().is_ok());
    }

    #[test]
    fn a_scaled_pack_keeps_its_resistances_and_bad_settings_are_named() {
        let d = DriveSettings {
            capacity_scale: 0.01,
            ..DriveSettings::default()
        };
        let b = d.battery();
        assert!((b.c_b - 8.2).abs() < 1e-12 && (b.c_c - 0.4074).abs() < 1e-12);
        assert_eq!(b.r_t, TwoCapacitorParams::TABLE_A2.r_t);
        for bad in [
            DriveSettings {
                capacity_scale: 0.0,
                ..d
            },
            DriveSettings {
                idle_current: -0.1,
                ..d
            },
            DriveSettings { k_p: f64::NAN, ..d },
        ] {
            let e = bad.validate().expect_err("refused").to_string();
            assert!(e.contains("plant."), "{e}");
        }
    }

    #[test]
    fn the_steady_surface_prices_what_the_plant_draws_in_steady_motion() {
        use super::super::battery::BatteryState;
        use super::super::motor::RobotState;
        use super::super::DrivePlant;
        use nalgebra::Vector2;
        let d = DriveSettings {
            idle_current: 1.0,
            ..DriveSettings::APPENDIX_A
        };
        let surface = d.steady_power_surface(8.1, 1.0).expect("valid");
        assert!((surface.m0 - 8.1).abs() < 1e-12 && (surface.m2 - 8.1).abs() < 1e-12);
        surface.validate().expect("a valid surface");
        surface
            .linear()
            .check_return(0.5, 1.0)
            .expect("Lemma 12 holds");
        // Commanded straight at 0.5 m/s, settled: the plant draws the surface's linear part
        // (within the pack's sag, a few mV below 8.1 V), and less than the whole surface.
        let at_rest = RobotState::at_rest(Vector2::zeros(), 0.0);
        let mut plant =
            DrivePlant::from_settings(&d, 0.1, at_rest, BatteryState::charged(8.1)).expect("valid");
        let u = Vector2::new(0.5, 0.0);
        plant.advance(&u, 5.0).expect("settle");
        let drawn = plant.advance_metered(&u, 1.0).expect("metered");
        // The surface is over the commanded speed, as the filter's (v, ω) are.
        let priced = surface.m0 + surface.m1 * 0.5;
        assert!(
            (drawn - priced).abs() < 0.01 * priced,
            "{drawn} J vs {priced} J"
        );
        assert!(surface.power(0.5, 0.0) >= drawn, "conservative");
        assert!(DriveSettings::APPENDIX_A
            .steady_power_surface(8.1, 1.0)
            .is_err());
    }

    #[test]
    fn settings_parse_from_a_partial_table_and_refuse_unknown_keys() {
        let d: DriveSettings =
            toml::from_str("capacity_scale = 0.5\nidle_current = 0.2").expect("parses");
        assert_eq!(d.capacity_scale, 0.5);
        assert_eq!(d.idle_current, 0.2);
        assert_eq!(d.k_p, CHOSEN_K_P);
        assert!(toml::from_str::<DriveSettings>("capacity = 0.5").is_err());
    }
}
