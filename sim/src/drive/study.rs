//! The case study of Figure A.1 (the rounded square (A.8) for several handle distances) and
//! the current-limit figures (A.9), (A.12), (A.14), (A.16)–(A.18), measured on the plant.

use nalgebra::{Matrix2, Vector2};
use serde::Serialize;

use super::battery::{BatteryState, TwoCapacitorParams, CHOSEN_INITIAL_VOLTAGE};
use super::motor::{DriveParams, RobotState};
use super::{DriveError, DrivePlant};

/// rad/s, the rate ω at which (A.8)'s target goes round (negative: clockwise).
pub const A8_OMEGA: f64 = -0.2;
/// m, the square's half-side α (A.8).
pub const A8_ALPHA: f64 = 4.0;
/// The superellipse exponent β (A.8): 100 rounds the corners over a few centimetres.
pub const A8_BETA: f64 = 100.0;
/// 1/s, the tracking gain `K_d` of (A.8) (chosen): a lag of ~0.4 m behind the 0.8 m/s target
/// on the edges, and an outer loop slower than the ~0.3 s wheel-speed loop.
pub const CHOSEN_K_D: f64 = 2.0;
/// m, the three handle distances (chosen): around the 0.1 m of the thesis's Figure A.2, from
/// well inside the wheel track (b = 0.165 m) to beyond it.
pub const CHOSEN_HANDLES: [f64; 3] = [0.05, 0.1, 0.2];
/// A, the current limit `I_max` of (A.10) (chosen): its speed bound (A.14) is about 1.1 m/s,
/// above the target's edge speed.
pub const CHOSEN_I_MAX: f64 = 0.3;
/// s, how long the straight run at the speed bound lasts: many wheel-loop time constants.
pub const STRAIGHT_RUN: f64 = 5.0;
/// s, the span at the end of the straight run over which its steady figures are read.
const STRAIGHT_TAIL: f64 = 2.0;
/// s, the trace's sampling period in the JSON report.
pub const TRACE_PERIOD: f64 = 0.1;

/// The rounded square of (A.8), read as the superellipse `|x/α|^β + |y/α|^β = 1` traced at
/// polar angle `ωt`: `x_d = α (|cos ωt|^β + |sin ωt|^β)^(−1/β) (cos ωt, sin ωt)`. (A.8) prints
/// `(cos^β + cos^β)^(1/β)`, which traces a circle, not a square.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RoundedSquare {
    /// m, half-side α.
    pub alpha: f64,
    /// Exponent β.
    pub beta: f64,
    /// rad/s, polar rate ω.
    pub omega: f64,
}

impl RoundedSquare {
    pub const APPENDIX_A: Self = Self {
        alpha: A8_ALPHA,
        beta: A8_BETA,
        omega: A8_OMEGA,
    };

    /// m, the target `x_d(t)` at time `t` (s).
    pub fn position(&self, t: f64) -> Vector2<f64> {
        let (sin, cos) = (self.omega * t).sin_cos();
        // Factor out the larger of |cos|, |sin| so the β-th powers cannot underflow.
        let (hi, lo) = if cos.abs() >= sin.abs() {
            (cos.abs(), sin.abs())
        } else {
            (sin.abs(), cos.abs())
        };
        let radius = self.alpha / hi * (1.0 + (lo / hi).powf(self.beta)).powf(-1.0 / self.beta);
        radius * Vector2::new(cos, sin)
    }

    /// A robot at rest with its handle point (at `handle` m) on `x_d(0)`, facing the target's
    /// initial motion.
    pub fn start_state(&self, handle: f64) -> RobotState {
        let p0 = self.position(0.0);
        let ahead = self.position(1e-3) - p0;
        let heading = ahead.y.atan2(ahead.x);
        let centre = p0 - handle * Vector2::new(heading.cos(), heading.sin());
        RobotState::at_rest(centre, heading)
    }

    /// s, one lap `2π/|ω|`.
    pub fn period(&self) -> f64 {
        std::f64::consts::TAU / self.omega.abs()
    }
}

/// Everything one study needs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudyConfig {
    pub params: DriveParams,
    pub battery: TwoCapacitorParams,
    /// V, both capacitors at the start.
    pub initial_voltage: f64,
    pub path: RoundedSquare,
    /// 1/s, `K_d` in `u = K_d (x_d − x)`.
    pub k_d: f64,
    /// m, the handle distances `l` to compare.
    pub handles: Vec<f64>,
    /// s, how long each run lasts.
    pub duration: f64,
    /// s, the integration step.
    pub dt: f64,
    /// A, the current limit of (A.10)/(A.14).
    pub i_max: f64,
}

impl Default for StudyConfig {
    /// Appendix A's study: one lap of the rounded square, the chosen gains and handles.
    fn default() -> Self {
        let params = DriveParams::APPENDIX_A;
        Self {
            params,
            battery: TwoCapacitorParams::TABLE_A2,
            initial_voltage: CHOSEN_INITIAL_VOLTAGE,
            path: RoundedSquare::APPENDIX_A,
            k_d: CHOSEN_K_D,
            handles: CHOSEN_HANDLES.to_vec(),
            duration: RoundedSquare::APPENDIX_A.period(),
            dt: super::DEFAULT_STEP_SHARE * params.electrical_time_constant(),
            i_max: CHOSEN_I_MAX,
        }
    }
}

/// One sample of a run's trace.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TraceSample {
    /// s.
    pub t: f64,
    /// m, the handle point.
    pub handle_point: [f64; 2],
    /// m, the axle centre.
    pub centre: [f64; 2],
    /// m, the target `x_d`.
    pub target: [f64; 2],
    /// V, `V_o`.
    pub voltage: f64,
    /// A, `I_t`.
    pub total_current: f64,
}

/// The figures of one run round the square.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HandleRun {
    /// m, handle distance `l`.
    pub handle: f64,
    /// m, RMS of `‖p − x_d‖` for the handle point `p` (the point `u` steers).
    pub rms_error: f64,
    /// m, RMS of `‖x − x_d‖` for the axle centre `x`.
    pub rms_centre_error: f64,
    /// m, largest `‖p − x_d‖`.
    pub max_error: f64,
    /// rad/s, RMS yaw rate `θ̇`: one lap needs 2π of turning; weaving adds to it.
    pub rms_yaw_rate: f64,
    /// V/s, mean `dV_o/dt`: the least-squares slope of `V_o` over the run.
    pub voltage_rate: f64,
    /// V, `V_o(0) − V_o(T)`.
    pub voltage_drop: f64,
    /// A, largest `I_t`.
    pub peak_total_current: f64,
    /// A, mean `I_t`.
    pub mean_total_current: f64,
    /// A, largest `‖I‖` (the quantity (A.10) limits).
    pub peak_current_norm: f64,
    /// V, largest armature voltage `|V_i|` (the model has no supply limit).
    pub peak_armature_voltage: f64,
    pub trace: Vec<TraceSample>,
}

/// Running sums for the figures of a run.
#[derive(Debug, Default)]
struct Tally {
    n: f64,
    err2: f64,
    centre2: f64,
    max_err: f64,
    yaw2: f64,
    // Least-squares sums of V_o against t.
    st: f64,
    sv: f64,
    stt: f64,
    stv: f64,
    peak_it: f64,
    sum_it: f64,
    peak_norm: f64,
    peak_volts: f64,
}

impl Tally {
    fn add(&mut self, plant: &DrivePlant, target: &Vector2<f64>, volts: f64) {
        let (t, v, it) = (plant.time(), plant.output_voltage(), plant.total_current());
        let e = (plant.handle_point() - target).norm();
        self.n += 1.0;
        self.err2 += e * e;
        self.centre2 += (plant.robot().position - target).norm_squared();
        self.max_err = self.max_err.max(e);
        self.yaw2 += plant.params().yaw_rate(&plant.robot().wheel_speeds).powi(2);
        self.st += t;
        self.sv += v;
        self.stt += t * t;
        self.stv += t * v;
        self.peak_it = self.peak_it.max(it);
        self.sum_it += it;
        self.peak_norm = self.peak_norm.max(plant.robot().currents.norm());
        self.peak_volts = self.peak_volts.max(volts);
    }

    /// V/s, least-squares slope of `V_o(t)`.
    fn slope(&self) -> f64 {
        let den = self.n * self.stt - self.st * self.st;
        if den > 0.0 {
            (self.n * self.stv - self.st * self.sv) / den
        } else {
            0.0
        }
    }
}

fn sample(plant: &DrivePlant, target: &Vector2<f64>) -> TraceSample {
    let (p, c) = (plant.handle_point(), plant.robot().position);
    TraceSample {
        t: plant.time(),
        handle_point: [p.x, p.y],
        centre: [c.x, c.y],
        target: [target.x, target.y],
        voltage: plant.output_voltage(),
        total_current: plant.total_current(),
    }
}

/// The plant at rest with its handle point on `x_d(0)`, facing the target's initial motion.
fn start_on_path(cfg: &StudyConfig, handle: f64) -> Result<DrivePlant, DriveError> {
    DrivePlant::new(
        cfg.params,
        cfg.battery,
        handle,
        cfg.path.start_state(handle),
        BatteryState::charged(cfg.initial_voltage),
    )
}

/// Track the rounded square with handle distance `handle` (m) for `cfg.duration`.
pub fn run_handle(cfg: &StudyConfig, handle: f64) -> Result<HandleRun, DriveError> {
    homeward_common::check::positive("k_d", cfg.k_d)?;
    homeward_common::check::positive("duration", cfg.duration)?;
    let mut plant = start_on_path(cfg, handle)?;
    let v0 = plant.output_voltage();
    let steps = (cfg.duration / cfg.dt).round() as u64;
    let every = ((TRACE_PERIOD / cfg.dt).round() as u64).max(1);
    let mut tally = Tally::default();
    let mut trace = Vec::new();
    for k in 0..steps {
        let target = cfg.path.position(plant.time());
        // (A.8) with the sign that drives the point toward x_d.
        let u = cfg.k_d * (target - plant.handle_point());
        let volts = plant.armature_voltage(&u).amax();
        tally.add(&plant, &target, volts);
        if k % every == 0 {
            trace.push(sample(&plant, &target));
        }
        plant.step(&u, cfg.dt)?;
    }
    let target = cfg.path.position(plant.time());
    trace.push(sample(&plant, &target));
    Ok(HandleRun {
        handle,
        rms_error: (tally.err2 / tally.n).sqrt(),
        rms_centre_error: (tally.centre2 / tally.n).sqrt(),
        max_error: tally.max_err,
        rms_yaw_rate: (tally.yaw2 / tally.n).sqrt(),
        voltage_rate: tally.slope(),
        voltage_drop: v0 - plant.output_voltage(),
        peak_total_current: tally.peak_it,
        mean_total_current: tally.sum_it / tally.n,
        peak_current_norm: tally.peak_norm,
        peak_armature_voltage: tally.peak_volts,
        trace,
    })
}

/// The steady straight run at the speed bound (A.14), against (A.9) and (A.16)–(A.18).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurrentLimit {
    /// A, `I_max`.
    pub i_max: f64,
    /// rad/(s·A), `Γ` (A.12).
    pub gamma: f64,
    /// rad/(s·A), `K_t/ν` (A.9).
    pub speed_per_current: f64,
    /// The P loop's steady `η̄/η_d = K_t/(νΓ)`.
    pub droop: f64,
    /// m/s, the bound `Γ r I_max/√2` (A.14), commanded in the straight run.
    pub speed_bound: f64,
    /// A, measured steady `‖I‖` at the end of the straight run (≈ `I_max`).
    pub measured_current_norm: f64,
    /// rad/(s·A), measured `η̄₁/Ī₁` (≈ `K_t/ν`).
    pub measured_speed_per_current: f64,
    /// m/s, measured speed of the robot (≈ droop × bound).
    pub measured_speed: f64,
    /// V/s, measured `dV_o/dt` over the run's tail.
    pub measured_voltage_rate: f64,
}

/// The battery's dominant mode (A.15)–(A.18).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DominantMode {
    /// 1/s, `λ`.
    pub lambda: f64,
    /// `γ`.
    pub gamma: f64,
    /// `𝒯`, row-major.
    pub transform: [[f64; 2]; 2],
    /// V/s, `ż₁` at the limit (A.16).
    pub z1_rate_at_limit: f64,
    /// V/(A·s), `k_e` as (A.18) prints it.
    pub k_e_as_printed: f64,
    /// V/s, the dominant mode's `dV_o/dt` at the limit, `ż₁/√2`.
    pub output_rate_at_limit: f64,
}

/// Everything `homeward-sim drive-study` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudyReport {
    pub config: StudyConfig,
    /// One per handle, in the order given.
    pub runs: Vec<HandleRun>,
    pub current_limit: CurrentLimit,
    pub dominant_mode: DominantMode,
    /// Figure A.1's claim: the smaller `l`, the faster `V_o` declines (`None`: under 2 runs).
    pub smaller_handle_drains_faster: Option<bool>,
}

/// Command the robot straight at the (A.14) bound from rest and read its steady figures.
pub fn straight_at_limit(cfg: &StudyConfig) -> Result<CurrentLimit, DriveError> {
    let p = &cfg.params;
    let bound = p.speed_bound(cfg.i_max);
    // Any handle: a command along the heading asks for no turning.
    let mut plant = DrivePlant::new(
        *p,
        cfg.battery,
        CHOSEN_HANDLES[1],
        RobotState::at_rest(Vector2::zeros(), 0.0),
        BatteryState::charged(cfg.initial_voltage),
    )?;
    let u = Vector2::new(bound, 0.0);
    let steps = (STRAIGHT_RUN / cfg.dt).round() as u64;
    let tail_from = STRAIGHT_RUN - STRAIGHT_TAIL;
    let mut tail = Tally::default();
    for _ in 0..steps {
        plant.step(&u, cfg.dt)?;
        if plant.time() >= tail_from {
            tail.add(&plant, &Vector2::zeros(), 0.0);
        }
    }
    let r = plant.robot();
    Ok(CurrentLimit {
        i_max: cfg.i_max,
        gamma: p.gamma(),
        speed_per_current: p.speed_per_current(),
        droop: p.droop(),
        speed_bound: bound,
        measured_current_norm: r.currents.norm(),
        measured_speed_per_current: r.wheel_speeds.x / r.currents.x,
        measured_speed: (r.wheel_speeds.x + r.wheel_speeds.y) * 0.5 * p.wheel_radius(),
        measured_voltage_rate: tail.slope(),
    })
}

/// The modal figures of the battery for the limit `i_max` (A).
pub fn dominant_mode(b: &TwoCapacitorParams, i_max: f64) -> DominantMode {
    let t: Matrix2<f64> = b.modal_transform();
    DominantMode {
        lambda: b.lambda(),
        gamma: b.gamma(),
        transform: [[t[(0, 0)], t[(0, 1)]], [t[(1, 0)], t[(1, 1)]]],
        z1_rate_at_limit: b.z1_rate_at_limit(i_max),
        k_e_as_printed: b.k_e_as_printed(),
        output_rate_at_limit: b.output_rate_per_limit_amp() * i_max,
    }
}

/// Run the whole study.
pub fn run_study(cfg: &StudyConfig) -> Result<StudyReport, DriveError> {
    homeward_common::check::positive("i_max", cfg.i_max)?;
    let mut runs = Vec::with_capacity(cfg.handles.len());
    for &l in &cfg.handles {
        tracing::debug!(handle = l, "drive study: running");
        runs.push(run_handle(cfg, l)?);
    }
    Ok(StudyReport {
        config: cfg.clone(),
        smaller_handle_drains_faster: smaller_drains_faster(&runs),
        runs,
        current_limit: straight_at_limit(cfg)?,
        dominant_mode: dominant_mode(&cfg.battery, cfg.i_max),
    })
}

/// Whether the voltage decline rate strictly falls as `l` grows (`None` under two runs).
pub fn smaller_drains_faster(runs: &[HandleRun]) -> Option<bool> {
    if runs.len() < 2 {
        return None;
    }
    let mut by_l: Vec<&HandleRun> = runs.iter().collect();
    by_l.sort_by(|a, b| a.handle.total_cmp(&b.handle));
    // voltage_rate is negative; a faster decline is a more negative rate.
    Some(
        by_l.windows(2)
            .all(|w| w[0].voltage_rate < w[1].voltage_rate),
    )
}
