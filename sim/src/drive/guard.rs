//! Figure A.2's energy-sufficiency layer for the drive plant: a QP of the form (6.3) over the
//! handle point's velocity `u`, with the current-limit barrier (A.10)–(A.11) and the voltage
//! barrier (A.18) with its condition (A.20).
//!
//! * (A.10) `h_I = I_max − ‖I‖` with (A.11) `−(Iᵀ/‖I‖) İ ≥ −p_I h_I` is a condition on `İ`
//!   at one instant; the current settles in `L/R` = 0.5 ms, faster than any guard can sample,
//!   and (A.11) sampled at 1 kHz made the command chatter and the plant diverge within 0.4 s.
//!   The guard keeps its sampled form instead: per wheel `|I_k| ≤ I_max/√2` (a box inside the
//!   disc `‖I‖ ≤ I_max`, touching it where both wheels draw alike, the case (A.14) and (A.16)
//!   are derived for; it also bounds `I_t = |I_1| + |I_2| ≤ √2 I_max`, which is what makes `k_e`
//!   below a bound), each side a barrier kept over the hold of the command, with `I(t+T)`
//!   predicted exactly from `L İ = −(K_p + K_w) η − R I + K_p D(θ) u` (`D(θ) u` the wheel-speed
//!   demand of (A.2)) for the wheel speeds `η` of the sample.
//! * (A.18) `h_s = V_o − V_min − (k_e/v_r)(D_cs − δ)`, `D_cs = ‖x − x_c‖` of the handle point;
//!   (A.20) `−k_e − (k_e/v_r)(x − x_c)ᵀu/D_cs ≥ −p_s h_s`: the voltage falls at most at `k_e`
//!   while `‖I‖ ≤ I_max`, and the way home at `v_r` costs `(k_e/v_r)` volts per metre.
//! * `k_e` is the dominant mode's rate at the current limit, `ż₁/√2 = √2 I_max/(C_b + C_c)`
//!   ((A.16)–(A.17)); (A.18) prints twice that (see `docs/drive.md`).
//!
//! When both rows cannot hold (the return speed is above what the current limit allows, as
//! Remark 18 warns), the robot goes home: the current row alone, toward the station at `v_r`.

use homeward_common::filter::{
    FilterSettings, Objective, Resolution, Row, RowClass, SafetyFilter, DIM,
};
use nalgebra::Vector2;
use serde::Serialize;

use super::battery::TwoCapacitorParams;
use super::motor::{self, DriveParams};
use super::{DriveError, DrivePlant};

/// The guard's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GuardSettings {
    /// A, `I_max` of (A.10).
    pub i_max: f64,
    /// 1/s, `p_I` of (A.11).
    pub p_i: f64,
    /// V, `V_min` of (A.18).
    pub v_min: f64,
    /// m/s, the return speed `v_r` of (A.18).
    pub v_r: f64,
    /// m, the threshold distance `δ` around the station centre.
    pub delta: f64,
    /// 1/s, `p_s` of (A.20).
    pub p_s: f64,
    /// m, the station centre `x_c`.
    pub station: [f64; 2],
}

impl GuardSettings {
    /// Every setting in its range.
    pub fn validate(&self) -> Result<(), DriveError> {
        use homeward_common::check::{finite, positive};
        positive("i_max", self.i_max)?;
        positive("p_i", self.p_i)?;
        positive("v_min", self.v_min)?;
        positive("v_r", self.v_r)?;
        positive("delta", self.delta)?;
        positive("p_s", self.p_s)?;
        finite("station.x", self.station[0])?;
        finite("station.y", self.station[1])?;
        Ok(())
    }

    /// V/s, the voltage's worst rate while `‖I‖ ≤ I_max`: the dominant mode's output rate at
    /// the limit, `√2 I_max/(C_b + C_c)` ((A.16)–(A.17)).
    pub fn k_e(&self, battery: &TwoCapacitorParams) -> f64 {
        -battery.output_rate_per_limit_amp() * self.i_max
    }
}

/// What the guard decided at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardStep {
    /// m/s, the command.
    pub u: Vector2<f64>,
    /// A, `h_I`.
    pub h_i: f64,
    /// V, `h_s`.
    pub h_s: f64,
    pub resolution: Resolution,
    /// Both rows could not hold: the robot was sent home under the current row alone.
    pub sent_home: bool,
}

/// The QP (6.3) with (A.11) and (A.20), over `z = [u_x, u_y, 0]`.
#[derive(Debug)]
pub struct DriveGuard {
    settings: GuardSettings,
    /// s, the guard's period `T`: the command is held that long.
    period: f64,
    k_e: f64,
    filter: SafetyFilter,
    rows: Vec<Row>,
}

/// Every row is in the one stage.
const ONE_STAGE: u8 = 0b1;

impl DriveGuard {
    /// The guard deciding every `period` seconds.
    pub fn new(
        settings: GuardSettings,
        battery: &TwoCapacitorParams,
        period: f64,
    ) -> Result<Self, DriveError> {
        settings.validate()?;
        homeward_common::check::positive("guard_period", period)?;
        Ok(Self {
            period,
            k_e: settings.k_e(battery),
            settings,
            filter: SafetyFilter::new(FilterSettings::default()),
            rows: Vec::with_capacity(2),
        })
    }

    /// V/s, the `k_e` of (A.18) in use.
    pub fn k_e(&self) -> f64 {
        self.k_e
    }

    /// m, `D_cs` of the handle point.
    pub fn distance(&self, plant: &DrivePlant) -> f64 {
        (plant.handle_point() - self.station()).norm()
    }

    fn station(&self) -> Vector2<f64> {
        Vector2::new(self.settings.station[0], self.settings.station[1])
    }

    /// A, `h_I` (A.10).
    pub fn h_i(&self, plant: &DrivePlant) -> f64 {
        self.settings.i_max - plant.robot().currents.norm()
    }

    /// V, `h_s` (A.18).
    pub fn h_s(&self, plant: &DrivePlant) -> f64 {
        let s = &self.settings;
        plant.output_voltage() - s.v_min - self.k_e / s.v_r * (self.distance(plant) - s.delta)
    }

    /// The current limit as rows on `u`, per wheel and sampled (see the module doc): each
    /// `h = I_max/√2 ∓ I_k` keeps `h(t+T) ≥ (1 − p_I T) h(t)`, with `I(t+T)` predicted from the
    /// armature loop over the hold: `L İ = −(K_p + K_w) η − R I + K_p D(θ) u` with `η` frozen
    /// (the wheels' time constant is hundreds of `L/R`).
    fn push_current_rows(&mut self, plant: &DrivePlant) {
        let p: &DriveParams = plant.params();
        let x = plant.robot();
        let decay = (-self.period * p.resistance / p.inductance).exp();
        let gain = (1.0 - decay) * p.k_p / p.resistance;
        // The demand D(θ) u is linear in u: its columns are the demands of the unit vectors.
        let col = |u: Vector2<f64>| motor::wheel_speed_demand(p, x.heading, plant.handle(), &u);
        let (d_x, d_y) = (col(Vector2::x()), col(Vector2::y()));
        let bound = self.settings.i_max / std::f64::consts::SQRT_2;
        let keep = 1.0 - (self.settings.p_i * self.period).min(1.0);
        for k in 0..2 {
            // I_k(t+T) = free_k + gain (D u)_k.
            let free = decay * x.currents[k]
                - (1.0 - decay) * (p.k_p + p.k_w) * x.wheel_speeds[k] / p.resistance;
            let du = [gain * d_x[k], gain * d_y[k]];
            for sign in [1.0, -1.0] {
                // bound − sign I_k(t+T) ≥ keep (bound − sign I_k(t)).
                let rhs = keep * (bound - sign * x.currents[k]) - bound + sign * free;
                self.rows.push(Row {
                    a: [-sign * du[0], -sign * du[1], 0.0],
                    rhs,
                    class: RowClass::CurrentLimit,
                    stages: ONE_STAGE,
                });
            }
        }
    }

    /// (A.20) as a row on `u`: `−(k_e/v_r)(x − x_c)ᵀu/D ≥ −p_s h_s + k_e`.
    fn voltage_row(&self, plant: &DrivePlant) -> Row {
        let s = &self.settings;
        let away = plant.handle_point() - self.station();
        let d = away.norm();
        let dir = if d > 0.0 { away / d } else { Vector2::zeros() };
        let g = -self.k_e / s.v_r;
        Row {
            a: [g * dir.x, g * dir.y, 0.0],
            rhs: -s.p_s * self.h_s(plant) + self.k_e,
            class: RowClass::DriveVoltage,
            stages: ONE_STAGE,
        }
    }

    /// The command closest to `nominal` (m/s) that keeps both barriers; when none does, home
    /// at `v_r` under the current limit alone, and at rest if even that fails.
    pub fn command(&mut self, plant: &DrivePlant, nominal: &Vector2<f64>) -> GuardStep {
        let (h_i, h_s) = (self.h_i(plant), self.h_s(plant));
        self.rows.clear();
        self.push_current_rows(plant);
        let currents = self.rows.len();
        self.rows.push(self.voltage_row(plant));
        let objective = |u: Vector2<f64>| Objective {
            weights: [1.0; DIM],
            nominal: [u.x, u.y, 0.0],
            speed_limit: None,
        };
        let out = self
            .filter
            .filter(&objective(*nominal), &self.rows, 1, [0.0; DIM]);
        let step = |z: [f64; DIM], resolution, sent_home| GuardStep {
            u: Vector2::new(z[0], z[1]),
            h_i,
            h_s,
            resolution,
            sent_home,
        };
        if !matches!(out.resolution, Resolution::Fallback { .. }) {
            return step(out.z, out.resolution, false);
        }
        let away = plant.handle_point() - self.station();
        let home = if away.norm() > 0.0 {
            -self.settings.v_r * away.normalize()
        } else {
            Vector2::zeros()
        };
        self.rows.truncate(currents);
        let out = self
            .filter
            .filter(&objective(home), &self.rows, 1, [0.0; DIM]);
        step(out.z, out.resolution, true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::battery::BatteryState;
    use crate::drive::motor::RobotState;

    /// The current each row predicts after one hold is what the plant draws then.
    #[test]
    fn the_rows_predict_the_current_after_the_hold() {
        let settings = GuardSettings {
            i_max: 0.3,
            p_i: 1000.0,
            v_min: 7.6,
            v_r: 0.8,
            delta: 0.3,
            p_s: 1.0,
            station: [0.0, 0.0],
        };
        let battery = TwoCapacitorParams::TABLE_A2;
        let period = 1e-3;
        let mut guard = DriveGuard::new(settings, &battery, period).expect("valid");
        let mut state = RobotState::at_rest(Vector2::new(2.0, 0.0), 0.3);
        state.wheel_speeds = Vector2::new(1.5, 1.1);
        state.currents = Vector2::new(0.12, -0.05);
        let mut plant = DrivePlant::new(
            DriveParams::APPENDIX_A,
            battery,
            0.1,
            state,
            BatteryState::charged(8.1),
        )
        .expect("valid");
        guard.rows.clear();
        guard.push_current_rows(&plant);
        let u = Vector2::new(0.4, -0.2);
        plant.advance(&u, period).expect("steps");
        let bound = settings.i_max / std::f64::consts::SQRT_2;
        // With p_I T = 1 each row reads bound − sign I_k(t+T) ≥ 0, i.e. a·u − rhs = that.
        for (k, sign) in [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)] {
            let row = guard.rows[2 * k + usize::from(sign < 0.0)];
            let predicted = bound - (row.a[0] * u.x + row.a[1] * u.y - row.rhs);
            let predicted = sign * predicted;
            let actual = plant.robot().currents[k];
            assert!(
                (predicted - actual).abs() < 0.02 * actual.abs().max(0.05),
                "wheel {k}: predicted {predicted} A, drew {actual} A"
            );
        }
    }
}
