//! FW2 (`mode = "path"`, thesis chapter 6) inside the agent's core: the core's [`Homing`]
//! filter on each accepted telemetry sample, and the planner's paths through Algorithm 2.
//!
//! FW2 is single-robot: path mode gossips no arrival estimate (it keeps its liveliness token).

use std::time::Instant;

use homeward_common::estimator::power::{PowerFit, PowerReport};
use homeward_common::filter::Resolution;
use homeward_common::homing::{
    Admission, Homing, HomingInput, HomingParams, HomingStep, RobotModel,
};
use homeward_common::power::ReturnStability;
use homeward_common::unicycle::HandleMap;
use homeward_common::wire::{CommandMode, PathMsg, Telemetry};
use homeward_common::Vec2;
use homeward_transport::config::ConfigError;

use crate::config::AgentConfig;
use crate::status::{AdmissionCounters, AdmissionView, PathView};

/// What one step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathDecision {
    pub u: Vec2,
    /// `(v, ω)` for a unicycle with a known heading.
    pub vw: Option<(f64, f64)>,
    pub mode: CommandMode,
    pub step_us: f64,
    pub fallback: bool,
}

/// The latest state the filter was fed.
#[derive(Debug, Clone, Copy)]
struct Sensed {
    stamp: f64,
    position: Vec2,
    heading: Option<f64>,
    energy: f64,
    power: f64,
}

/// The path-mode controller.
#[derive(Debug)]
pub struct PathMode {
    homing: Homing,
    params: HomingParams,
    stability: ReturnStability,
    map: Option<HandleMap>,
    sensed: Option<Sensed>,
    nominal: Vec2,
    was_inside: Option<bool>,
    step: Option<HomingStep>,
    command: Vec2,
    vw: Option<(f64, f64)>,
    mode: CommandMode,
    admissions: AdmissionCounters,
    last_admission: Option<AdmissionView>,
    charges: u64,
    arrivals: u64,
    energy_on_arrival: Option<f64>,
    min_h_e: Option<f64>,
    /// The online fit of (6.5), when `[power_fit]` is enabled.
    power_fit: Option<PowerFit>,
}

fn mode_of(resolution: Resolution) -> CommandMode {
    match resolution {
        Resolution::PassedThrough => CommandMode::Passed,
        Resolution::Fallback { .. } => CommandMode::FallbackReturn,
        Resolution::Modified | Resolution::Relaxed { .. } => CommandMode::Filtered,
    }
}

fn kind(a: &Admission) -> &'static str {
    match a {
        Admission::Admitted => "admitted",
        Admission::Sequential { .. } => "sequential",
        Admission::Frozen => "frozen",
        Admission::Readmitted { .. } => "readmitted",
        Admission::Invalid { .. } => "invalid",
    }
}

impl PathMode {
    /// Builds the controller from a validated path-mode configuration.
    pub fn new(cfg: &AgentConfig) -> Result<Self, ConfigError> {
        let (params, stability) = cfg.homing_params()?;
        // The first path starts at the robot: reset on the first telemetry.
        let homing = Homing::new(params, params.station.center)
            .map_err(|e| ConfigError::invalid("path", e.to_string()))?;
        let power_fit = cfg
            .power_fit
            .enabled
            .then(|| PowerFit::new(params.settings.robot.linear(), cfg.power_fit))
            .transpose()
            .map_err(|e| ConfigError::invalid(format!("power_fit.{}", e.name), e.to_string()))?;
        let map = match params.settings.robot {
            RobotModel::Unicycle { reserve, .. } => Some(HandleMap {
                handle: reserve.handle,
                ..HandleMap::default()
            }),
            RobotModel::SingleIntegrator { .. } => None,
        };
        Ok(Self {
            homing,
            params,
            stability,
            map,
            sensed: None,
            nominal: Vec2::zeros(),
            was_inside: None,
            step: None,
            command: Vec2::zeros(),
            vw: None,
            mode: CommandMode::LostStop,
            admissions: AdmissionCounters::default(),
            last_admission: None,
            charges: 0,
            arrivals: 0,
            energy_on_arrival: None,
            min_h_e: None,
            power_fit,
        })
    }

    /// The core's parameters.
    pub fn params(&self) -> &HomingParams {
        &self.params
    }

    /// Lemma 12's figures.
    pub fn stability(&self) -> ReturnStability {
        self.stability
    }

    /// Offers a planner's path to Algorithm 2 at the latest sensed state; `Err` if there is
    /// no state to offer it at yet.
    pub fn on_path(
        &mut self,
        msg: &PathMsg,
        now: f64,
    ) -> Result<Admission, (&'static str, String)> {
        let Some(sensed) = self.sensed else {
            return Err((
                "no_state",
                "no telemetry yet: a path needs the robot's position and energy".to_owned(),
            ));
        };
        let waypoints: Vec<Vec2> = msg
            .waypoints
            .iter()
            .map(|p| Vec2::new(p[0], p[1]))
            .collect();
        // (6.47b) is checked at the nominal command: P(u_nom) of the straight-line model.
        let nominal_power = self
            .params
            .settings
            .robot
            .linear()
            .power(self.nominal.norm());
        let admission =
            self.homing
                .offer(&waypoints, sensed.position, sensed.energy, nominal_power);
        match &admission {
            Admission::Admitted => self.admissions.admitted += 1,
            Admission::Sequential { .. } => self.admissions.sequential += 1,
            Admission::Frozen => self.admissions.frozen += 1,
            Admission::Readmitted { .. } => self.admissions.readmitted += 1,
            Admission::Invalid { .. } => self.admissions.invalid += 1,
        }
        let changed = self
            .last_admission
            .as_ref()
            .is_none_or(|l| kind(&l.admission) != kind(&admission));
        let (h_e, reason) = match &admission {
            Admission::Sequential { h_e } | Admission::Readmitted { h_e } => (Some(*h_e), None),
            Admission::Invalid { reason } => (None, Some(reason.as_str())),
            _ => (None, None),
        };
        let n = msg.waypoints.len();
        let s = self.homing.s();
        if changed || matches!(admission, Admission::Invalid { .. }) {
            tracing::info!(
                admission = kind(&admission),
                waypoints = n,
                s,
                h_e,
                reason,
                energy = sensed.energy,
                "path offered"
            );
        } else {
            tracing::debug!(
                admission = kind(&admission),
                waypoints = n,
                s,
                h_e,
                "path offered"
            );
        }
        self.last_admission = Some(AdmissionView {
            stamp: now,
            plan_stamp: msg.stamp,
            waypoints: n,
            admission: admission.clone(),
        });
        Ok(admission)
    }

    /// One step on an accepted telemetry sample `t` (with `energy`), `dt` fleet seconds after
    /// the previous one, with the mission's fresh `nominal`.
    pub fn step(&mut self, t: &Telemetry, dt: f64, nominal: Vec2) -> PathDecision {
        self.nominal = nominal;
        let energy = t.energy.unwrap_or(0.0);
        // E counts up from the last charge: a drop is a charge.
        let charged = self.sensed.is_some_and(|s| energy < s.energy - 1e-9);
        let power = t.power.unwrap_or_else(|| self.model_power());
        self.fit_power(t, dt);
        let sensed = Sensed {
            stamp: t.stamp,
            position: Vec2::new(t.position[0], t.position[1]),
            heading: t.heading,
            energy,
            power,
        };
        if self.sensed.is_none() {
            // The first path starts at the robot, not where the controller was built.
            self.homing.reset(sensed.position);
        }
        if charged {
            self.charges += 1;
            self.homing.reset(sensed.position);
            tracing::info!(charges = self.charges, "charged; the reference starts over");
        }
        let inside = self.homing.arrived(sensed.position);
        if inside && self.was_inside == Some(false) {
            self.arrivals += 1;
            let eoa = self.params.settings.e_nom - sensed.energy;
            self.energy_on_arrival = Some(eoa);
            if eoa < 0.0 {
                tracing::error!(eoa, "arrived over the energy budget");
            } else {
                tracing::info!(eoa, arrivals = self.arrivals, "arrived at the station");
            }
        }
        self.was_inside = Some(inside);
        self.sensed = Some(sensed);

        let t0 = Instant::now();
        let step = self.homing.step(
            &HomingInput {
                position: sensed.position,
                energy: sensed.energy,
                power: sensed.power,
                nominal: self.nominal,
                heading: sensed.heading,
            },
            dt,
        );
        let qp_us = t0.elapsed().as_secs_f64() * 1e6;
        let u = Vec2::new(step.u[0], step.u[1]);
        let vw = match (self.map, sensed.heading) {
            (Some(m), Some(h)) => Some(m.inputs(h, u)),
            _ => None,
        };
        if self.step.is_some_and(|p| p.returning != step.returning) {
            tracing::info!(
                returning = step.returning,
                s = step.s,
                h_e = step.h_e,
                energy = sensed.energy,
                "return state change"
            );
        }
        self.min_h_e = Some(self.min_h_e.map_or(step.h_e, |m| m.min(step.h_e)));
        let mode = mode_of(step.resolution);
        self.step = Some(step);
        self.command = u;
        self.vw = vw;
        self.mode = mode;
        PathDecision {
            u,
            vw,
            mode,
            step_us: qp_us,
            fallback: matches!(step.resolution, Resolution::Fallback { .. }),
        }
    }

    /// Feeds the power fit with the reported power and the command in force since the last
    /// sample (the robot's own power only: none is modelled in its place, none while docked).
    fn fit_power(&mut self, t: &Telemetry, dt: f64) {
        let (Some(fit), Some(power)) = (self.power_fit.as_mut(), t.power) else {
            return;
        };
        // None in the station, nor before the robot's position is known.
        let Some(sensed) = self.sensed else {
            return;
        };
        if self.homing.arrived(sensed.position) {
            return;
        }
        let (speed, turn) = match self.vw {
            Some((v, w)) => (v.abs(), Some(w)),
            None => (self.command.norm(), None),
        };
        if let Err(skip) = fit.observe(dt, speed, turn, power) {
            tracing::trace!(reason = skip.as_str(), "power sample left out of the fit");
        }
    }

    /// The power fit's figures and Lemma 12 with it, when the fit is on.
    pub fn power_report(&self) -> Option<PowerReport> {
        let s = self.stability;
        self.power_fit.as_ref().map(|f| f.report(s.v_r, s.u_max))
    }

    /// The last known position of the controlled point.
    pub fn known_position(&self) -> Option<Vec2> {
        self.sensed.map(|s| s.position)
    }

    /// `(v, ω)` of `u` at the last known heading (unicycles).
    pub fn inputs(&self, u: Vec2) -> Option<(f64, f64)> {
        match (self.map, self.sensed.and_then(|s| s.heading)) {
            (Some(m), Some(h)) => Some(m.inputs(h, u)),
            _ => None,
        }
    }

    /// Records a command the daemon sent on its own (telemetry loss), so that the modelled
    /// power follows what the robot was told.
    pub fn commanded(&mut self, u: Vec2, mode: CommandMode) {
        self.command = u;
        self.vw = self.inputs(u);
        self.mode = mode;
    }

    /// W, the power model at the last command: `P_u(v, ω)` (6.51) or `P(‖u‖)` (6.5).
    fn model_power(&self) -> f64 {
        match (self.params.settings.robot, self.vw) {
            (RobotModel::Unicycle { power, .. }, Some((v, w))) => power.power(v, w),
            (robot, _) => robot.linear().power(self.command.norm()),
        }
    }

    /// The status feed's `path` object.
    pub fn view(&self) -> PathView {
        PathView {
            stamp: self.sensed.map(|s| s.stamp),
            position: self.sensed.map(|s| [s.position.x, s.position.y]),
            heading: self.sensed.and_then(|s| s.heading),
            energy: self.sensed.map(|s| s.energy),
            power: self.sensed.map(|s| s.power),
            e_nom: self.params.settings.e_nom,
            policy: self.homing.policy(),
            step: self.step,
            min_h_e: self.min_h_e,
            command: [self.command.x, self.command.y],
            v: self.vw.map(|(v, _)| v),
            omega: self.vw.map(|(_, w)| w),
            mode: self.mode,
            admissions: self.admissions,
            last_admission: self.last_admission.clone(),
            counters: self.homing.counters(),
            charges: self.charges,
            arrivals: self.arrivals,
            energy_on_arrival: self.energy_on_arrival,
            stability: self.stability,
            power_fit: self.power_report(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ENV_PREFIX;
    use homeward_transport::config::{Loader, Override};

    fn robot_io() -> PathMode {
        let cfg: AgentConfig = Loader::new(ENV_PREFIX)
            .overrides(
                ["mode=path", "model.u_max=1.0", "path.e_nom=2000"]
                    .iter()
                    .map(|s| Override::parse_assignment("--set", s).expect("assignment")),
            )
            .load()
            .expect("valid path config");
        PathMode::new(&cfg).expect("path mode")
    }

    fn with(settings: &[&str]) -> PathMode {
        let base = ["mode=path", "model.u_max=1.0", "path.e_nom=2000"];
        let cfg: AgentConfig = Loader::new(ENV_PREFIX)
            .overrides(
                base.iter()
                    .chain(settings)
                    .map(|s| Override::parse_assignment("--set", s).expect("assignment")),
            )
            .load()
            .expect("valid path config");
        PathMode::new(&cfg).expect("path mode")
    }

    /// The robot reports the power of a drag four times the configured one while the core
    /// commands it (`sqrt(m0/m2)` 0.87 → 0.44 m/s): the fit finds Lemma 12 broken at its
    /// `v_r` = 0.5 m/s and the return underpriced.
    #[test]
    fn the_power_fit_learns_from_the_reported_power() {
        use homeward_common::estimator::power::Lemma12;
        let mut p = with(&["power_fit.enabled=true", "path.v_r=0.5"]);
        let configured = p.params().settings.robot.linear();
        let heavy = homeward_common::power::PowerModel {
            m2: 4.0 * configured.m2,
            ..configured
        };
        // Far from the station, straight ahead at speeds the mission varies.
        let mut stamp = 0.0;
        for k in 0..3000 {
            stamp += 0.1;
            let v = 0.05 + 0.3 * (1.0 + (0.01 * f64::from(k)).sin());
            let commanded = p.view().command;
            let w = heavy.power(commanded[0].hypot(commanded[1]));
            let t = Telemetry {
                stamp,
                position: [5.0, 0.0],
                heading: None,
                voltage: None,
                energy: Some(1.0),
                power: Some(w),
            };
            p.step(&t, 0.1, Vec2::new(v, 0.0));
        }
        let r = p.power_report().expect("the fit is on");
        assert!(r.samples > 2000, "{r:?}");
        assert!((r.fitted.m2 / heavy.m2 - 1.0).abs() < 0.1, "{r:?}");
        assert_eq!(r.lemma_12, Lemma12::Broken, "{r:?}");
        assert!(r.underpriced);
        assert!(p.view().power_fit.is_some());
        // Off by default: no fit, no report.
        assert!(robot_io().power_report().is_none());
    }

    #[test]
    fn the_power_fit_needs_path_mode() {
        let cfg: Result<AgentConfig, _> = Loader::new(ENV_PREFIX)
            .overrides(
                ["power_fit.enabled=true"]
                    .iter()
                    .map(|s| Override::parse_assignment("--set", s).expect("assignment")),
            )
            .load();
        let e = cfg.expect_err("refused in voltage mode");
        assert!(e.to_string().contains("power_fit.enabled"), "{e}");
    }

    fn telemetry(position: [f64; 2], energy: Option<f64>) -> Telemetry {
        Telemetry {
            stamp: 1.0,
            position,
            heading: Some(0.0),
            voltage: None,
            energy,
            power: None,
        }
    }

    #[test]
    fn a_path_needs_a_state_first() {
        let mut p = robot_io();
        let plan = PathMsg {
            stamp: 0.0,
            waypoints: vec![[3.0, 0.0], [0.0, 0.0]],
        };
        assert_eq!(p.on_path(&plan, 0.0).map_err(|e| e.0), Err("no_state"));
        assert!(p.view().step.is_none());
        assert_eq!(p.known_position(), None);
    }

    #[test]
    fn robot_io_steps_models_power_and_counts_charges() {
        let mut p = robot_io();
        let d = p.step(
            &telemetry([3.0, 0.0], Some(100.0)),
            0.1,
            Vec2::new(0.5, 0.0),
        );
        assert!(d.vw.is_some(), "a unicycle with a heading gets (v, ω)");
        let plan = PathMsg {
            stamp: 0.0,
            waypoints: vec![[3.0, 0.0], [3.0, 2.0], [0.0, 0.0]],
        };
        assert_eq!(p.on_path(&plan, 0.1), Ok(Admission::Admitted));
        let v = p.view();
        assert_eq!(v.admissions.admitted, 1);
        // No measured power: the model at the last command, at least the idle power m0.
        assert!(v.power.is_some_and(|w| w >= 21.0), "{:?}", v.power);
        // E drops: a charge.
        p.step(&telemetry([0.1, 0.0], Some(5.0)), 0.1, Vec2::zeros());
        assert_eq!(p.view().charges, 1);
    }
}
