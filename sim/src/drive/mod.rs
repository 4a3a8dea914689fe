//! Appendix A's differential-drive robot with motor dynamics, as a truth plant: the battery
//! drains with the motor currents the robot actually draws, not with an assumed discharge law.
//!
//! * [`motor`]: the robot (A.1), the wheel-speed loop (A.2)–(A.4), the closed loop (A.5), the
//!   total current (A.6), the steady-state current relations (A.9), (A.12), (A.14).
//! * [`battery`]: the two-capacitor battery (A.7) with Table A.2, its modal form (A.15)–(A.18).
//! * [`study`]: the rounded-square case study of Figure A.1 for several handle distances.
//! * [`guard`]: the current-limit (A.10)–(A.11) and voltage (A.18), (A.20) barriers in one QP;
//!   [`patrol`]: Figure A.2, patrolling under that guard until it sends the robot home.
//!
//! Deterministic and synchronous: [`DrivePlant::step`] advances by the caller's `dt` with a
//! fixed-step fourth-order Runge–Kutta, the command `u` held over the step. The fastest time
//! constant sets the step: the electrical `L/R`, or for a much smaller pack the exchange between
//! the battery's capacitors `1/|λ|` (A.15). [`DrivePlant::max_step`] refuses anything coarser
//! than half of it (RK4's real-axis stability limit is 2.79 time constants; tests check the
//! closed loop's eigenvalues stay inside RK4's region at the default step). See `docs/drive.md`.

use homeward_common::check::{positive, ValueError};
use nalgebra::{SVector, Vector2};

pub mod battery;
pub mod guard;
pub mod motor;
pub mod patrol;
pub mod settings;
pub mod study;
#[cfg(test)]
mod tests;

use battery::{BatteryState, TwoCapacitorParams};
use motor::{DriveParams, RobotState, RobotVector};

/// Errors of the drive plant and its study.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DriveError {
    #[error(transparent)]
    Parameter(#[from] ValueError),
    #[error(
        "step {dt} s must be positive and at most {max} s (half the fastest time constant, L/R or the battery's 1/|λ|)"
    )]
    Step { dt: f64, max: f64 },
    #[error("the plant state is not finite at t = {time} s")]
    NonFinite { time: f64 },
    #[error("the reduced inertia SᵀMS is singular")]
    Singular,
}

/// The largest step, as a share of the fastest time constant (`L/R` for Table A.2).
pub const MAX_STEP_SHARE: f64 = 0.5;
/// The step the study uses, as a share of the fastest time constant: five RK4 steps per
/// time constant.
pub const DEFAULT_STEP_SHARE: f64 = 0.2;

/// One classical RK4 step of `ẋ = f(x)` (the input held over the step).
fn rk4<const N: usize, E>(
    x: &SVector<f64, N>,
    dt: f64,
    mut f: impl FnMut(&SVector<f64, N>) -> Result<SVector<f64, N>, E>,
) -> Result<SVector<f64, N>, E> {
    let k1 = f(x)?;
    let k2 = f(&(x + k1 * (0.5 * dt)))?;
    let k3 = f(&(x + k2 * (0.5 * dt)))?;
    let k4 = f(&(x + k3 * dt))?;
    Ok(x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0))
}

/// Robot (9 states) then battery (2 states).
type PlantVector = SVector<f64, 11>;

/// The energy-augmented differential-drive robot under the closed loop (A.5), its battery
/// (A.7) fed by the total motor current (A.6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrivePlant {
    params: DriveParams,
    battery_params: TwoCapacitorParams,
    /// m, handle distance `l` of (5.44)/(A.2).
    handle: f64,
    robot: RobotState,
    battery: BatteryState,
    /// A, drawn besides the motors ([`settings::DriveSettings::idle_current`]; 0 in (A.6)).
    idle_current: f64,
    /// A, each wheel driver's limit `I_max/√2` ([`settings::DriveSettings::current_limit`]).
    wheel_current_limit: Option<f64>,
    /// s, time since the start.
    time: f64,
}

impl DrivePlant {
    /// A plant with validated parameters and handle distance `handle` (m).
    pub fn new(
        params: DriveParams,
        battery_params: TwoCapacitorParams,
        handle: f64,
        robot: RobotState,
        battery: BatteryState,
    ) -> Result<Self, DriveError> {
        params.validate()?;
        battery_params.validate()?;
        positive("handle", handle)?;
        Ok(Self {
            params,
            battery_params,
            handle,
            robot,
            battery,
            idle_current: 0.0,
            wheel_current_limit: None,
            time: 0.0,
        })
    }

    /// The plant of a scenario's settings: Table A.1/A.2 changed as `settings` says.
    pub fn from_settings(
        settings: &settings::DriveSettings,
        handle: f64,
        robot: RobotState,
        battery: BatteryState,
    ) -> Result<Self, DriveError> {
        settings.validate()?;
        let mut plant = Self::new(
            settings.params(),
            settings.battery(),
            handle,
            robot,
            battery,
        )?;
        plant.idle_current = settings.idle_current;
        plant.wheel_current_limit = settings.current_limit.map(|i| i / std::f64::consts::SQRT_2);
        Ok(plant)
    }

    pub fn params(&self) -> &DriveParams {
        &self.params
    }

    pub fn battery_params(&self) -> &TwoCapacitorParams {
        &self.battery_params
    }

    pub fn handle(&self) -> f64 {
        self.handle
    }

    pub fn robot(&self) -> &RobotState {
        &self.robot
    }

    pub fn battery(&self) -> &BatteryState {
        &self.battery
    }

    /// s, time since the start.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// s, the fastest time constant: the armature's `L/R`, or the exchange between the two
    /// capacitors `1/|λ|` (A.15), which a much smaller pack makes the faster.
    fn fastest_time_constant(&self) -> f64 {
        let battery = 1.0 / self.battery_params.lambda().abs();
        self.params.electrical_time_constant().min(battery)
    }

    /// s, the coarsest step [`Self::step`] accepts.
    pub fn max_step(&self) -> f64 {
        MAX_STEP_SHARE * self.fastest_time_constant()
    }

    /// s, the step the study uses.
    pub fn default_step(&self) -> f64 {
        DEFAULT_STEP_SHARE * self.fastest_time_constant()
    }

    /// m, the handle point (the single integrator that follows `u`).
    pub fn handle_point(&self) -> Vector2<f64> {
        self.robot.handle_point(self.handle)
    }

    /// A, total current `I_t` (A.6), plus the idle current if one is set.
    pub fn total_current(&self) -> f64 {
        self.robot.total_current() + self.idle_current
    }

    /// V, the battery's terminal voltage `V_o` (A.7).
    pub fn output_voltage(&self) -> f64 {
        self.battery
            .output_voltage(&self.battery_params, self.total_current())
    }

    /// V, the armature voltages (A.4) the loop applies now for the command `u` (m/s).
    pub fn armature_voltage(&self, u: &Vector2<f64>) -> Vector2<f64> {
        let demand = motor::wheel_speed_demand(&self.params, self.robot.heading, self.handle, u);
        let volts = motor::armature_voltage(&self.params, &self.robot.wheel_speeds, &demand);
        self.limited(&self.robot, volts)
    }

    /// Advance by `dt` (s) under the single-integrator command `u` (m/s) of the handle point.
    pub fn step(&mut self, u: &Vector2<f64>, dt: f64) -> Result<(), DriveError> {
        let max = self.max_step();
        if !(dt > 0.0 && dt <= max) {
            return Err(DriveError::Step { dt, max });
        }
        let x = self.vector();
        let next = rk4(&x, dt, |x| self.rates(x, u))?;
        if !next.iter().all(|v| v.is_finite()) {
            return Err(DriveError::NonFinite { time: self.time });
        }
        self.robot = RobotState::from_vector(&next.fixed_rows::<9>(0).into_owned());
        self.battery = BatteryState::from_vector(&next.fixed_rows::<2>(9).into_owned());
        self.time += dt;
        Ok(())
    }

    /// Advance by any `dt` (s) under `u` (m/s), in equal sub-steps no coarser than
    /// [`Self::default_step`]: for callers on a slower clock, e.g. a fleet simulator's step.
    pub fn advance(&mut self, u: &Vector2<f64>, dt: f64) -> Result<(), DriveError> {
        self.advance_metered(u, dt).map(|_| ())
    }

    /// [`Self::advance`], returning the energy (J) the battery delivered, `∫ V_o I_t dt`
    /// (trapezoidal over each sub-step).
    pub fn advance_metered(&mut self, u: &Vector2<f64>, dt: f64) -> Result<f64, DriveError> {
        if !(dt.is_finite() && dt >= 0.0) {
            return Err(DriveError::Step {
                dt,
                max: f64::INFINITY,
            });
        }
        let n = (dt / self.default_step()).ceil().max(1.0);
        let h = dt / n;
        let mut power = self.output_voltage() * self.total_current();
        let mut energy = 0.0;
        for _ in 0..n as u64 {
            self.step(u, h)?;
            let next = self.output_voltage() * self.total_current();
            energy += 0.5 * (power + next) * h;
            power = next;
        }
        Ok(energy)
    }

    /// Move the robot by `offset` (m), e.g. pushed back out of a wall; nothing else changes.
    pub fn translate(&mut self, offset: &Vector2<f64>) {
        self.robot.position += offset;
    }

    /// At rest where it stands (wheels stopped, no current): e.g. after a wait at the station
    /// that is not simulated step by step.
    pub fn halt(&mut self) {
        self.robot = RobotState {
            wheel_speeds: Vector2::zeros(),
            currents: Vector2::zeros(),
            ..self.robot
        };
    }

    /// A battery swap: both capacitors back to `volts` (V); the robot keeps its motion.
    pub fn recharge(&mut self, volts: f64) {
        self.battery = BatteryState::charged(volts);
    }

    /// The armature voltages a current-limited driver applies: within `K_w η ± R I_lim`, where
    /// `L İ = V − K_w η − R I` cannot push `|I|` past `I_lim` (A.3).
    fn limited(&self, robot: &RobotState, volts: Vector2<f64>) -> Vector2<f64> {
        let Some(limit) = self.wheel_current_limit else {
            return volts;
        };
        let p = &self.params;
        volts.zip_map(&robot.wheel_speeds, |v, eta| {
            let back_emf = p.k_w * eta;
            v.clamp(
                back_emf - p.resistance * limit,
                back_emf + p.resistance * limit,
            )
        })
    }

    fn vector(&self) -> PlantVector {
        let mut x = PlantVector::zeros();
        x.fixed_rows_mut::<9>(0).copy_from(&self.robot.to_vector());
        x.fixed_rows_mut::<2>(9).copy_from(&self.battery.vector());
        x
    }

    /// The closed loop (A.5) with the battery (A.7) fed by (A.6).
    fn rates(&self, x: &PlantVector, u: &Vector2<f64>) -> Result<PlantVector, DriveError> {
        let robot = RobotState::from_vector(&RobotVector::from(x.fixed_rows::<9>(0)));
        let battery = BatteryState::from_vector(&Vector2::new(x[9], x[10]));
        let demand = motor::wheel_speed_demand(&self.params, robot.heading, self.handle, u);
        let volts = self.limited(
            &robot,
            motor::armature_voltage(&self.params, &robot.wheel_speeds, &demand),
        );
        let robot_dot =
            motor::robot_rates(&self.params, &robot, &volts).ok_or(DriveError::Singular)?;
        let battery_dot = battery.rates(
            &self.battery_params,
            robot.total_current() + self.idle_current,
        );
        let mut dx = PlantVector::zeros();
        dx.fixed_rows_mut::<9>(0).copy_from(&robot_dot);
        dx.fixed_rows_mut::<2>(9).copy_from(&battery_dot);
        Ok(dx)
    }
}

/// Advance the battery alone by `dt` (s) under a constant drawn current `i_t` (A), RK4.
pub fn battery_step(
    battery: &BatteryState,
    params: &TwoCapacitorParams,
    i_t: f64,
    dt: f64,
) -> BatteryState {
    let next = rk4(&battery.vector(), dt, |v| {
        Ok::<_, std::convert::Infallible>(BatteryState::from_vector(v).rates(params, i_t))
    });
    match next {
        Ok(v) => BatteryState::from_vector(&v),
        Err(never) => match never {},
    }
}
