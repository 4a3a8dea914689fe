//! Plants: the robot's kinematics, its true battery, and the charging dock.
//!
//! The same plant backs the in-process simulator and the simulated robot (`homeward-sim robot`).

use homeward_common::battery::ExponentialBattery;
use homeward_common::Vec2;

use crate::drive::battery::{BatteryState, CHOSEN_INITIAL_VOLTAGE};
use crate::drive::motor::RobotState;
use crate::drive::settings::DriveSettings;
use crate::drive::{DriveError, DrivePlant};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// How the robot moves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Kinematics {
    /// `ẋ = u`, with `‖u‖` clamped to the speed limit.
    SingleIntegrator,
    /// Unicycle following the single-integrator command through the handle-point map (5.44):
    /// `v = cos θ u_x + sin θ u_y`, `ω = (−sin θ u_x + cos θ u_y)/ℓ`; the handle point
    /// `x + ℓ (cos θ, sin θ)` then moves with `u`.
    Unicycle {
        /// m, handle distance `ℓ`.
        handle: f64,
    },
    /// Appendix A's differential drive with motor dynamics (`crate::drive`, (A.1)–(A.7)): the
    /// handle point follows `u` through the wheel-speed loop, and the true battery is the
    /// two-capacitor model drained by the motor currents, in place of the exponential law.
    DifferentialDrive {
        /// m, handle distance `ℓ`.
        handle: f64,
        /// The plant's settable parameters (default: Table A.1/A.2 and the chosen ones).
        #[serde(default)]
        plant: DriveSettings,
    },
}

impl Kinematics {
    /// m, the handle distance of a unicycle or differential drive.
    pub fn handle(&self) -> Option<f64> {
        match *self {
            Kinematics::SingleIntegrator => None,
            Kinematics::Unicycle { handle } | Kinematics::DifferentialDrive { handle, .. } => {
                Some(handle)
            }
        }
    }

    /// A differential drive with the default plant.
    pub fn differential_drive(handle: f64) -> Self {
        Kinematics::DifferentialDrive {
            handle,
            plant: DriveSettings::default(),
        }
    }

    /// The differential drive's plant settings, checked (no-op for the other kinematics).
    pub fn validate_plant(&self) -> Result<(), DriveError> {
        match self {
            Kinematics::DifferentialDrive { plant, .. } => plant.validate(),
            _ => Ok(()),
        }
    }
}

/// The robot body: pose and kinematics.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// m, the controlled point (the handle point for a unicycle).
    pub position: Vec2,
    /// rad, heading (unicycle only; kept at 0 for a single integrator).
    pub heading: f64,
    pub kinematics: Kinematics,
    /// m/s, speed limit on the controlled point.
    pub speed_limit: f64,
    /// The motor-and-battery plant of a [`Kinematics::DifferentialDrive`] body (boxed: the
    /// other bodies of a fleet stay small).
    drive: Option<Box<DrivePlant>>,
}

impl Body {
    pub fn new(position: Vec2, heading: f64, kinematics: Kinematics, speed_limit: f64) -> Self {
        let drive = match kinematics {
            Kinematics::DifferentialDrive { handle, plant } => {
                // At rest, the handle point on `position`; the caller's battery sets the voltage.
                let centre = position - handle * Vec2::new(heading.cos(), heading.sin());
                DrivePlant::from_settings(
                    &plant,
                    handle,
                    RobotState::at_rest(centre, heading),
                    BatteryState::charged(CHOSEN_INITIAL_VOLTAGE),
                )
                .inspect_err(|e| tracing::warn!("differential drive not built: {e}"))
                .ok()
                .map(Box::new)
            }
            _ => None,
        };
        Self {
            position,
            heading,
            kinematics,
            speed_limit,
            drive,
        }
    }

    /// The differential drive's plant, if this body has one.
    pub fn drive(&self) -> Option<&DrivePlant> {
        self.drive.as_deref()
    }

    /// Put the controlled point at `p` (walls and obstacles push the body back); a
    /// differential drive's plant moves with it.
    pub fn place(&mut self, p: Vec2) {
        if let Some(d) = self.drive.as_mut() {
            d.translate(&(p - self.position));
        }
        self.position = p;
    }

    /// A battery swap to `volts` (V) for a differential drive's battery; no-op otherwise.
    pub fn recharge(&mut self, volts: f64) {
        if let Some(d) = self.drive.as_mut() {
            d.recharge(volts);
        }
    }

    /// Clamp `u` to the speed limit.
    pub fn limit(&self, u: Vec2) -> Vec2 {
        let n = u.norm();
        if n > self.speed_limit && n > 0.0 {
            u * (self.speed_limit / n)
        } else {
            u
        }
    }

    /// `(v, ω)` of the unicycle map (5.44) for a command `u`; `None` for a single integrator.
    pub fn unicycle_inputs(&self, u: Vec2) -> Option<(f64, f64)> {
        match self.kinematics {
            Kinematics::SingleIntegrator => None,
            Kinematics::Unicycle { handle } | Kinematics::DifferentialDrive { handle, .. } => {
                let (s, c) = self.heading.sin_cos();
                Some((c * u.x + s * u.y, (-s * u.x + c * u.y) / handle))
            }
        }
    }

    /// Advance by `dt` under command `u`; returns the velocity actually applied to the point.
    pub fn advance(&mut self, u: Vec2, dt: f64) -> Vec2 {
        let u = self.limit(u);
        match self.kinematics {
            Kinematics::SingleIntegrator => {
                self.position += u * dt;
                u
            }
            Kinematics::Unicycle { handle } => {
                // Integrate the wheel-centre pose exactly for constant (v, ω), then place the
                // handle point again; this is the unicycle, not the integrator it imitates.
                let (v, w) = self.unicycle_inputs(u).unwrap_or((0.0, 0.0));
                let th = self.heading;
                let centre = self.position - handle * Vec2::new(th.cos(), th.sin());
                let th1 = th + w * dt;
                let centre1 = if w.abs() < 1e-9 {
                    centre + v * dt * Vec2::new(th.cos(), th.sin())
                } else {
                    centre + (v / w) * Vec2::new(th1.sin() - th.sin(), th.cos() - th1.cos())
                };
                self.heading = th1;
                let p1 = centre1 + handle * Vec2::new(th1.cos(), th1.sin());
                let applied = (p1 - self.position) / dt;
                self.position = p1;
                applied
            }
            Kinematics::DifferentialDrive { .. } => self.advance_drive(u, dt),
        }
    }

    /// The differential drive's step: the plant sub-steps `dt` at `L/R/5`.
    fn advance_drive(&mut self, u: Vec2, dt: f64) -> Vec2 {
        let Some(d) = self.drive.as_mut() else {
            return Vec2::zeros();
        };
        if let Err(e) = d.advance(&u, dt) {
            tracing::warn!("differential drive step failed: {e}");
        }
        let p1 = d.handle_point();
        self.heading = d.robot().heading;
        let applied = if dt > 0.0 {
            (p1 - self.position) / dt
        } else {
            Vec2::zeros()
        };
        self.position = p1;
        applied
    }
}

/// The true battery of a simulated robot: its own discharge parameters (which may differ from
/// the model the robot's agent uses) and optional Gaussian measurement noise.
#[derive(Debug, Clone, PartialEq)]
pub struct BatteryPlant {
    pub truth: ExponentialBattery,
    /// V, the true voltage.
    pub voltage: f64,
    /// V, standard deviation of the measurement noise (0: exact).
    pub noise_std: f64,
}

impl BatteryPlant {
    pub fn full(truth: ExponentialBattery, noise_std: f64) -> Self {
        Self {
            truth,
            voltage: truth.v0(),
            noise_std,
        }
    }

    /// Discharge exactly for `dt` seconds (5.6).
    pub fn discharge(&mut self, dt: f64) {
        self.voltage = self.truth.discharge(self.voltage, dt);
    }

    /// Discharge for `dt` seconds as `body` drew: a differential drive's terminal voltage
    /// (A.7) if it has one (its plant already advanced), (5.6) otherwise.
    pub fn discharge_with(&mut self, body: &Body, dt: f64) {
        match body.drive() {
            Some(d) => self.voltage = d.output_voltage(),
            None => self.discharge(dt),
        }
    }

    /// Battery swap: back to `V0`.
    pub fn swap(&mut self) {
        self.voltage = self.truth.v0();
    }

    /// Capacity fade at a charge: the true `k_e` grows by the share `ageing`.
    pub fn age(&mut self, ageing: f64) {
        if ageing > 0.0 {
            let t = self.truth;
            if let Ok(b) = ExponentialBattery::new(t.v0(), t.k_b(), t.k_e() * (1.0 + ageing)) {
                self.truth = b;
            }
        }
    }

    /// A measurement: the true voltage plus noise drawn from `rng` (Box–Muller).
    pub fn measure(&self, rng: &mut ChaCha8Rng) -> f64 {
        if self.noise_std <= 0.0 {
            return self.voltage;
        }
        let u1: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
        let u2: f64 = rng.gen();
        let g = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
        self.voltage + self.noise_std * g
    }
}

/// The charging dock: inside the station radius the robot is held for `T_ch`, then its battery
/// is swapped (Theorem 5, thesis §5.7).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Dock {
    /// Outside the station.
    Free,
    /// Held since `since` (s), until `since + T_ch`.
    Charging { since: f64 },
    /// Charged and still inside, on its way out.
    Charged,
}

impl Dock {
    /// Update at time `now` given whether the robot is inside; returns `true` when a charge
    /// completes this step (the caller swaps the battery).
    pub fn update(&mut self, now: f64, inside: bool, t_ch: f64) -> bool {
        match *self {
            Dock::Free if inside => {
                *self = Dock::Charging { since: now };
                false
            }
            Dock::Charging { since } if now - since >= t_ch => {
                *self = Dock::Charged;
                true
            }
            Dock::Charged if !inside => {
                *self = Dock::Free;
                false
            }
            _ => false,
        }
    }

    pub fn holding(&self) -> bool {
        matches!(self, Dock::Charging { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use homeward_common::battery::TABLE_5_1;
    use rand::SeedableRng;

    #[test]
    fn single_integrator_respects_the_speed_limit() {
        let mut b = Body::new(Vec2::zeros(), 0.0, Kinematics::SingleIntegrator, 0.3);
        let applied = b.advance(Vec2::new(3.0, 4.0), 1.0);
        assert!((applied.norm() - 0.3).abs() < 1e-12);
        assert!((b.position - Vec2::new(0.18, 0.24)).norm() < 1e-12);
    }

    #[test]
    fn unicycle_handle_point_follows_the_command() {
        // For small dt the handle point moves with u (the point of (5.44)).
        let mut b = Body::new(
            Vec2::new(1.0, 1.0),
            0.3,
            Kinematics::Unicycle { handle: 0.05 },
            1.0,
        );
        let u = Vec2::new(0.1, -0.05);
        let applied = b.advance(u, 1e-4);
        assert!((applied - u).norm() < 1e-4, "{applied:?}");
    }

    #[test]
    fn a_differential_drive_follows_the_command_and_its_currents_drain_the_battery() {
        let kin = Kinematics::differential_drive(0.1);
        let mut body = Body::new(Vec2::new(1.0, 0.5), 0.0, kin, 0.5);
        let mut battery = BatteryPlant::full(TABLE_5_1.battery(), 0.0);
        body.recharge(battery.voltage);
        // At rest with no command nothing moves and nothing drains.
        for _ in 0..5 {
            body.advance(Vec2::zeros(), 0.1);
            battery.discharge_with(&body, 0.1);
        }
        assert_eq!(body.position, Vec2::new(1.0, 0.5));
        assert_eq!(battery.voltage, 8.1);
        // Along the heading at 0.3 m/s for 3 s: the handle point moves along x (the wheels
        // lag the command by ~0.24 s and settle at 0.95 of it) and the motors drain the pack.
        for _ in 0..30 {
            body.advance(Vec2::new(0.3, 0.0), 0.1);
            battery.discharge_with(&body, 0.1);
        }
        let moved = body.position - Vec2::new(1.0, 0.5);
        assert!(
            moved.x > 0.7 && moved.x < 0.9 && moved.y.abs() < 1e-9,
            "{moved:?}"
        );
        assert!(
            battery.voltage < 8.1 - 1e-4 && battery.voltage > 8.0,
            "{}",
            battery.voltage
        );
        // Pushed back by a wall, the plant moves with the body.
        body.place(Vec2::new(1.5, 0.5));
        let drive = body.drive().expect("a differential drive has a plant");
        assert!((drive.handle_point() - body.position).norm() < 1e-12);
        body.recharge(8.1);
        assert_eq!(
            *body.drive().expect("plant").battery(),
            BatteryState::charged(8.1)
        );
        // How a scenario or robot configuration names it.
        let named: Kinematics =
            serde_json::from_str(r#"{"type": "differential_drive", "handle": 0.1}"#).expect("json");
        assert_eq!(named, kin);
        assert_eq!(named.handle(), Some(0.1));
    }

    #[test]
    fn a_scaled_pack_drains_faster_and_an_idle_load_drains_at_rest() {
        let drop_after = |plant: DriveSettings, u: Vec2| {
            let kin = Kinematics::DifferentialDrive { handle: 0.1, plant };
            let mut body = Body::new(Vec2::zeros(), 0.0, kin, 0.5);
            let mut battery = BatteryPlant::full(TABLE_5_1.battery(), 0.0);
            body.recharge(8.1);
            for _ in 0..20 {
                body.advance(u, 0.1);
                battery.discharge_with(&body, 0.1);
            }
            // The charge drawn, as the fall of the charge-weighted capacitor voltage (the
            // terminal also sags with the current, which does not scale with the pack).
            let d = body.drive().expect("a drive");
            let (p, b) = (d.battery_params(), d.battery());
            let mean = (p.c_b * b.v_cb + p.c_c * b.v_cc) / (p.c_b + p.c_c);
            (8.1 - mean, 8.1 - battery.voltage)
        };
        let ahead = Vec2::new(0.3, 0.0);
        let (full, _) = drop_after(DriveSettings::default(), ahead);
        let (tenth, _) = drop_after(
            DriveSettings {
                capacity_scale: 0.1,
                ..DriveSettings::default()
            },
            ahead,
        );
        // The same currents from a tenth of the capacitance: ten times the fall.
        assert!((tenth / full - 10.0).abs() < 0.01, "{full} {tenth}");
        assert_eq!(
            drop_after(DriveSettings::default(), Vec2::zeros()),
            (0.0, 0.0)
        );
        let (charge, terminal) = drop_after(
            DriveSettings {
                idle_current: 0.5,
                ..DriveSettings::default()
            },
            Vec2::zeros(),
        );
        // 0.5 A for 2 s from 860.74 F; the terminal sits below the capacitors by at most the
        // current through the pack's resistances, (R_t + R_e + R_c) I = 1.35 mV at 0.5 A.
        let expected = 0.5 * 2.0 / 860.74;
        assert!((charge - expected).abs() < 1e-7, "{charge} vs {expected}");
        assert!(
            terminal > charge && terminal < charge + 0.5 * 0.0027,
            "{terminal}"
        );
        let bad = Kinematics::DifferentialDrive {
            handle: 0.1,
            plant: DriveSettings {
                capacity_scale: -1.0,
                ..DriveSettings::default()
            },
        };
        assert!(bad.validate_plant().is_err());
    }

    #[test]
    fn noise_is_deterministic_per_seed() {
        let bat = TABLE_5_1.battery();
        let p = BatteryPlant::full(bat, 0.01);
        let mut a = ChaCha8Rng::seed_from_u64(7);
        let mut b = ChaCha8Rng::seed_from_u64(7);
        assert_eq!(p.measure(&mut a), p.measure(&mut b));
        assert_eq!(BatteryPlant::full(bat, 0.0).measure(&mut a), 8.1);
    }

    #[test]
    fn dock_holds_for_t_ch_then_releases() {
        let mut d = Dock::Free;
        assert!(!d.update(10.0, true, 25.0));
        assert!(d.holding());
        assert!(!d.update(34.9, true, 25.0));
        assert!(d.update(35.0, true, 25.0));
        assert!(!d.holding());
        // Still inside right after the charge: not held again until it has left.
        assert!(!d.update(35.1, true, 25.0));
        assert_eq!(d, Dock::Charged);
        assert!(!d.update(36.0, false, 25.0));
        assert_eq!(d, Dock::Free);
    }
}
