//! Figure A.2: the robot patrols the rounded square (A.8) under the guard of [`super::guard`]
//! until its voltage barrier sends it home, for several return speeds. Each run ends when the
//! handle point is within `δ` of the station, or at `max_duration`.

use nalgebra::Vector2;
use serde::Serialize;

use super::battery::{BatteryState, TwoCapacitorParams, CHOSEN_INITIAL_VOLTAGE};
use super::guard::{DriveGuard, GuardSettings, GuardStep};
use super::motor::DriveParams;
use super::study::{RoundedSquare, CHOSEN_I_MAX, CHOSEN_K_D};
use super::{DriveError, DrivePlant};
use homeward_common::filter::Resolution;

/// V, `V_min` of Figure A.2.
pub const FIGURE_A2_V_MIN: f64 = 7.6;
/// m, `δ` of Figure A.2.
pub const FIGURE_A2_DELTA: f64 = 0.3;
/// m, `l` of Figure A.2.
pub const FIGURE_A2_HANDLE: f64 = 0.1;
/// m/s, the two return speeds of Figure A.2.
pub const FIGURE_A2_RETURN_SPEEDS: [f64; 2] = [0.8, 1.5];
/// 1/s, `p_I` (chosen): the current settles in `L/R` = 0.5 ms, so the barrier may close in at
/// a tenth of the 1 kHz guard rate without the sampled loop overshooting.
pub const CHOSEN_P_I: f64 = 100.0;
/// 1/s, `p_s` (chosen).
pub const CHOSEN_P_S: f64 = 1.0;
/// s, the guard's period (chosen): twice `L/R`, so the current row sees the current it shapes.
pub const CHOSEN_GUARD_PERIOD: f64 = 1e-3;
/// s, the trace's sampling period.
const TRACE_PERIOD: f64 = 1.0;

/// One patrol-and-return study.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PatrolConfig {
    pub params: DriveParams,
    pub battery: TwoCapacitorParams,
    /// V, both capacitors at the start.
    pub initial_voltage: f64,
    pub path: RoundedSquare,
    /// 1/s, `K_d` of the patrol's nominal `u = K_d (x_d − x)`.
    pub k_d: f64,
    /// m, `l`.
    pub handle: f64,
    /// The guard; `v_r` is replaced by each of `return_speeds`.
    pub guard: GuardSettings,
    /// m/s, one run per return speed.
    pub return_speeds: Vec<f64>,
    /// s, how often the guard decides.
    pub guard_period: f64,
    /// s, a run that has not come home by then is stopped.
    pub max_duration: f64,
}

impl Default for PatrolConfig {
    /// Figure A.2's runs, from a full battery.
    fn default() -> Self {
        Self {
            params: DriveParams::APPENDIX_A,
            battery: TwoCapacitorParams::TABLE_A2,
            initial_voltage: CHOSEN_INITIAL_VOLTAGE,
            path: RoundedSquare::APPENDIX_A,
            k_d: CHOSEN_K_D,
            handle: FIGURE_A2_HANDLE,
            guard: GuardSettings {
                i_max: CHOSEN_I_MAX,
                p_i: CHOSEN_P_I,
                v_min: FIGURE_A2_V_MIN,
                v_r: FIGURE_A2_RETURN_SPEEDS[0],
                delta: FIGURE_A2_DELTA,
                p_s: CHOSEN_P_S,
                station: [0.0, 0.0],
            },
            return_speeds: FIGURE_A2_RETURN_SPEEDS.to_vec(),
            guard_period: CHOSEN_GUARD_PERIOD,
            max_duration: 4000.0,
        }
    }
}

/// One sample of a run's trace.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PatrolSample {
    /// s.
    pub t: f64,
    /// m, the handle point.
    pub handle_point: [f64; 2],
    /// V, `V_o`.
    pub voltage: f64,
    /// V, `h_s`.
    pub h_s: f64,
    /// A, `‖I‖`.
    pub current_norm: f64,
}

/// The figures of one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PatrolRun {
    /// m/s, `v_r`.
    pub v_r: f64,
    /// V/s, the `k_e` of (A.18) the guard used.
    pub k_e: f64,
    /// The handle point came within `δ` of the station.
    pub arrived: bool,
    /// s, when the return began: the first guard step that changed the patrol's command while
    /// `h_s` was below 10 mV (a current row may be what changed it); `None`: never.
    pub return_start: Option<f64>,
    /// s, when the run ended (arrival or `max_duration`).
    pub end: f64,
    /// V, `V_o − V_min` when the run ended.
    pub margin_at_end: f64,
    /// V, least `V_o − V_min` over the run.
    pub min_margin: f64,
    /// V, least `h_s` over the run.
    pub min_h_s: f64,
    /// A, largest `‖I‖` over the run.
    pub max_current_norm: f64,
    /// Guard steps with `‖I‖ > 1.01 I_max`, and all guard steps.
    pub steps_over_limit: u64,
    pub steps: u64,
    /// Guard steps at which both rows could not hold (the robot was sent home).
    pub sent_home: u64,
    /// Guard steps the QP could not solve at all (the robot was held at rest).
    pub fallbacks: u64,
    /// m/s, the handle point's mean speed from the return's start to the end.
    pub return_speed: Option<f64>,
    /// V/s, the mean `dV_o/dt` from the return's start to the end.
    pub return_voltage_rate: Option<f64>,
    pub trace: Vec<PatrolSample>,
}

/// Everything `homeward-sim drive-return` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PatrolReport {
    pub config: PatrolConfig,
    /// m/s, the speed bound (A.14) at `I_max`.
    pub speed_bound: f64,
    pub runs: Vec<PatrolRun>,
}

/// The plant at rest with its handle point on `x_d(0)`, facing the target's initial motion.
fn start(cfg: &PatrolConfig) -> Result<DrivePlant, DriveError> {
    DrivePlant::new(
        cfg.params,
        cfg.battery,
        cfg.handle,
        cfg.path.start_state(cfg.handle),
        BatteryState::charged(cfg.initial_voltage),
    )
}

/// Running figures of a run.
struct Tally {
    min_margin: f64,
    min_h_s: f64,
    max_current: f64,
    over: u64,
    steps: u64,
    sent_home: u64,
    fallbacks: u64,
    /// (t, handle point, V_o) when the return began.
    return_start: Option<(f64, Vector2<f64>, f64)>,
    /// m, handle-point path length since the return began.
    return_path: f64,
}

impl Tally {
    fn add(&mut self, plant: &DrivePlant, g: &GuardStep, settings: &GuardSettings) {
        let current = plant.robot().currents.norm();
        self.min_margin = self.min_margin.min(plant.output_voltage() - settings.v_min);
        self.min_h_s = self.min_h_s.min(g.h_s);
        self.max_current = self.max_current.max(current);
        self.over += u64::from(current > 1.01 * settings.i_max);
        self.steps += 1;
        self.sent_home += u64::from(g.sent_home);
        self.fallbacks += u64::from(matches!(g.resolution, Resolution::Fallback { .. }));
    }
}

/// One run with return speed `v_r`.
pub fn run_patrol(cfg: &PatrolConfig, v_r: f64) -> Result<PatrolRun, DriveError> {
    homeward_common::check::positive("k_d", cfg.k_d)?;
    homeward_common::check::positive("max_duration", cfg.max_duration)?;
    let settings = GuardSettings { v_r, ..cfg.guard };
    let mut guard = DriveGuard::new(settings, &cfg.battery, cfg.guard_period)?;
    let mut plant = start(cfg)?;
    let mut t = Tally {
        min_margin: f64::INFINITY,
        min_h_s: f64::INFINITY,
        max_current: 0.0,
        over: 0,
        steps: 0,
        sent_home: 0,
        fallbacks: 0,
        return_start: None,
        return_path: 0.0,
    };
    let every = ((TRACE_PERIOD / cfg.guard_period).round() as u64).max(1);
    let mut trace = Vec::new();
    let mut arrived = false;
    while plant.time() < cfg.max_duration {
        let p = plant.handle_point();
        if guard.distance(&plant) <= settings.delta {
            arrived = true;
            break;
        }
        let nominal = cfg.k_d * (cfg.path.position(plant.time()) - p);
        let g = guard.command(&plant, &nominal);
        t.add(&plant, &g, &settings);
        if t.return_start.is_none()
            && (g.sent_home || (g.u - nominal).norm() > 1e-9)
            && g.h_s < 0.01
        {
            t.return_start = Some((plant.time(), p, plant.output_voltage()));
        }
        if t.steps % every == 1 {
            trace.push(sample(&plant, g.h_s));
        }
        plant.advance(&g.u, cfg.guard_period)?;
        if t.return_start.is_some() {
            t.return_path += (plant.handle_point() - p).norm();
        }
    }
    trace.push(sample(&plant, guard.h_s(&plant)));
    let end = plant.time();
    let since = t.return_start.map(|(t0, _, v0)| (end - t0, v0));
    Ok(PatrolRun {
        v_r,
        k_e: guard.k_e(),
        arrived,
        return_start: t.return_start.map(|r| r.0),
        end,
        margin_at_end: plant.output_voltage() - settings.v_min,
        min_margin: t.min_margin.min(plant.output_voltage() - settings.v_min),
        min_h_s: t.min_h_s,
        max_current_norm: t.max_current,
        steps_over_limit: t.over,
        steps: t.steps,
        sent_home: t.sent_home,
        fallbacks: t.fallbacks,
        return_speed: since.filter(|s| s.0 > 0.0).map(|s| t.return_path / s.0),
        return_voltage_rate: since
            .filter(|s| s.0 > 0.0)
            .map(|(dt, v0)| (plant.output_voltage() - v0) / dt),
        trace,
    })
}

fn sample(plant: &DrivePlant, h_s: f64) -> PatrolSample {
    let p = plant.handle_point();
    PatrolSample {
        t: plant.time(),
        handle_point: [p.x, p.y],
        voltage: plant.output_voltage(),
        h_s,
        current_norm: plant.robot().currents.norm(),
    }
}

/// Every return speed of `cfg`, in order.
pub fn run_patrols(cfg: &PatrolConfig) -> Result<PatrolReport, DriveError> {
    let runs = cfg
        .return_speeds
        .iter()
        .map(|&v_r| run_patrol(cfg, v_r))
        .collect::<Result<_, _>>()?;
    Ok(PatrolReport {
        config: cfg.clone(),
        speed_bound: cfg.params.speed_bound(cfg.guard.i_max),
        runs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A short run: the battery starts 10 mV above `V_min`.
    fn short() -> PatrolConfig {
        PatrolConfig {
            initial_voltage: FIGURE_A2_V_MIN + 0.01,
            max_duration: 200.0,
            ..PatrolConfig::default()
        }
    }

    /// The guard holds the current at its limit (to the few per cent the wheels' motion
    /// within one hold adds), and so the voltage falls no faster than `k_e` on the way home.
    #[test]
    fn the_guard_limits_the_current_and_so_the_drain_on_the_way_home() {
        for v_r in FIGURE_A2_RETURN_SPEEDS {
            let r = run_patrol(&short(), v_r).expect("runs");
            let i_max = short().guard.i_max;
            assert!(r.arrived, "v_r {v_r}: the robot came home: {:?}", r.end);
            assert!(
                r.return_start.is_some(),
                "v_r {v_r}: the voltage row sent it home"
            );
            assert!(
                r.max_current_norm <= 1.05 * i_max,
                "v_r {v_r}: max ||I|| {} A",
                r.max_current_norm
            );
            assert!(
                (r.steps_over_limit as f64) < 0.02 * r.steps as f64,
                "v_r {v_r}: {} of {} steps over 1.01 I_max",
                r.steps_over_limit,
                r.steps
            );
            let rate = r.return_voltage_rate.expect("a return");
            assert!(
                rate >= -1.05 * r.k_e && rate < 0.0,
                "v_r {v_r}: dV_o/dt {rate} V/s on the way home, k_e {}",
                r.k_e
            );
            assert_eq!(r.fallbacks, 0, "v_r {v_r}: the QP always solved");
        }
    }

    /// Without the guard's rows binding (a slow nominal well inside the limit), the command
    /// passes through unchanged.
    #[test]
    fn far_from_both_limits_the_nominal_passes_through() {
        let cfg = PatrolConfig {
            max_duration: 2.0,
            k_d: 0.05,
            ..PatrolConfig::default()
        };
        let settings = GuardSettings {
            v_r: 0.8,
            ..cfg.guard
        };
        let mut guard = DriveGuard::new(settings, &cfg.battery, cfg.guard_period).expect("valid");
        let plant = start(&cfg).expect("valid");
        // From rest the current may close a tenth (p_I T) of its gap to the limit per hold.
        let nominal = Vector2::new(0.0, -0.001);
        let g = guard.command(&plant, &nominal);
        assert_eq!(g.resolution, Resolution::PassedThrough);
        assert_eq!(g.u, nominal);
        assert!(g.h_s > 0.4 && g.h_i > 0.29, "{g:?}");
    }
}
