//! FW1 (`mode = "voltage"`, thesis chapter 5) inside the agent's core: the step on each
//! accepted telemetry sample, the separation the robots in view can keep, the alarms, and the
//! self-consistent estimate the agent gossips.

use std::time::Instant;

use homeward_common::agent::{
    Action, Agent, AgentParams, OwnState, PeerView, StepInput, StepOutput,
};
use homeward_common::battery::ExponentialBattery;
use homeward_common::estimator::BatteryEstimator;
use homeward_common::filter::{FallbackReason, Resolution};
use homeward_common::ids::RobotId;
use homeward_common::peers::FleetCapacity;
use homeward_common::wire::{CommandMode, Discharge, Estimate, Phase, Telemetry};
use homeward_common::Vec2;

pub use homeward_common::capacity::OVER_CAPACITY_SHARE;

/// The state the last step used and what it decided.
#[derive(Debug, Clone)]
pub struct LastStep {
    /// s (fleet), the telemetry stamp the step answered.
    pub stamp: f64,
    pub position: Vec2,
    /// V, measured.
    pub voltage: f64,
    /// V, the `V_m` that `t_a` is computed with (before this step's `η`; after the jump on
    /// entering the station).
    pub v_m: f64,
    /// s, own arrival time (5.20) at `stamp`.
    pub t_a: f64,
    pub out: Option<StepOutput>,
    pub command: Vec2,
    pub mode: CommandMode,
}

/// What one step produced for the daemon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    pub command: Vec2,
    pub mode: CommandMode,
    /// µs spent in the core's step.
    pub step_us: f64,
}

/// The capacity alarm: the configured `δ_t` exceeds what the robots in view allow.
#[derive(Debug, Clone, PartialEq)]
pub struct OverCapacity {
    /// s (fleet), since when.
    pub since: f64,
    pub capacity: FleetCapacity,
    /// s, the separation kept instead.
    pub delta_t_kept: f64,
}

/// FW1's part of the agent.
#[derive(Debug)]
pub struct VoltageMode {
    agent: Agent,
    params: AgentParams,
    t_ch: f64,
    own: OwnState,
    last: Option<LastStep>,
    /// s (fleet), a first step's `dt` and the most a step may integrate.
    first_dt: f64,
    max_dt: f64,
    pub charges: u64,
    pub arrivals: u64,
    pub fallbacks: u64,
    pub short_of_energy: u64,
    pub step_errors: u64,
    pub capacity: Option<FleetCapacity>,
    pub over_capacity: Option<OverCapacity>,
    /// s (fleet), since when the commands are fallbacks (`None`: not now).
    pub fallback_since: Option<f64>,
    /// The online battery estimator (`[estimator] enabled`).
    estimator: Option<BatteryEstimator>,
    /// Model updates the agent refused (it keeps the last valid one).
    pub model_refused: u64,
}

impl VoltageMode {
    pub fn new(agent: Agent, initial_v_m: f64, t_ch: f64, first_dt: f64, max_dt: f64) -> Self {
        let params = agent.params().clone();
        Self {
            agent,
            params,
            t_ch,
            own: OwnState {
                position: Vec2::zeros(),
                voltage: 0.0,
                v_m: initial_v_m,
                phase: Phase::Mission,
            },
            last: None,
            first_dt,
            max_dt,
            charges: 0,
            arrivals: 0,
            fallbacks: 0,
            short_of_energy: 0,
            step_errors: 0,
            capacity: None,
            over_capacity: None,
            fallback_since: None,
            estimator: None,
            model_refused: 0,
        }
    }

    /// Fit the battery online with `estimator` (its configured model is this agent's); the
    /// pairwise barriers then keep its `spacing_guard` (validated with its settings).
    pub fn with_estimator(mut self, estimator: BatteryEstimator) -> Self {
        if self
            .agent
            .set_spacing_guard(estimator.settings().spacing_guard)
            .is_err()
        {
            self.model_refused += 1;
        }
        self.estimator = Some(estimator);
        self
    }

    pub fn estimator(&self) -> Option<&BatteryEstimator> {
        self.estimator.as_ref()
    }

    pub fn estimator_mut(&mut self) -> Option<&mut BatteryEstimator> {
        self.estimator.as_mut()
    }

    /// Pass one raw voltage through the estimator: the voltage to step with, and the models
    /// (arrival times, energy row) installed in the agent.
    fn estimate_battery(&mut self, dt: f64, measured: f64) -> f64 {
        let Some(e) = self.estimator.as_mut() else {
            return measured;
        };
        let load = self.last.as_ref().map_or(0.0, |l| l.command.norm());
        let discharging = self.own.phase != Phase::Charging;
        let r = e.observe(dt, measured, load, discharging);
        let ok = self.agent.set_battery(r.model).is_ok()
            && self.agent.set_reserve(Some(r.reserve)).is_ok();
        if ok {
            self.params.battery = r.model;
        } else {
            self.model_refused += 1;
        }
        r.voltage
    }

    /// The battery model arrival times are predicted with (the configured one, or the fit).
    pub fn battery(&self) -> ExponentialBattery {
        self.params.battery
    }

    pub fn params(&self) -> &AgentParams {
        &self.params
    }

    pub fn own(&self) -> &OwnState {
        &self.own
    }

    pub fn last(&self) -> Option<&LastStep> {
        self.last.as_ref()
    }

    /// The discharge model it advertises.
    pub fn discharge(&self) -> Discharge {
        let b = self.params.battery;
        Discharge {
            v0: b.v0(),
            k_b: b.k_b(),
            k_e: b.k_e(),
            v_lb: self.params.v_lb,
        }
    }

    /// The separation to keep given the robots in view, raising or clearing the alarm.
    fn separation(&mut self, now: f64, capacity: FleetCapacity) -> f64 {
        let delta_t = self.params.delta_t;
        let over = delta_t > capacity.delta_t_cr;
        let kept = homeward_common::capacity::separation_kept(delta_t, capacity.delta_t_cr);
        match (&mut self.over_capacity, over) {
            (None, true) => {
                tracing::error!(
                    robots = capacity.robots,
                    delta_t,
                    delta_t_cr = capacity.delta_t_cr,
                    delta_t_kept = kept,
                    neediest = capacity.neediest.as_ref().map(RobotId::as_str),
                    "OVER CAPACITY: the robots in view cannot keep delta_t (5.38); keeping {kept:.1} s apart, energy first"
                );
                self.over_capacity = Some(OverCapacity {
                    since: now,
                    capacity: capacity.clone(),
                    delta_t_kept: kept,
                });
            }
            (Some(o), true) => {
                o.capacity = capacity.clone();
                o.delta_t_kept = kept;
            }
            (Some(o), false) => {
                tracing::info!(
                    robots = capacity.robots,
                    since = o.since,
                    "capacity alarm cleared: delta_t is feasible again"
                );
                self.over_capacity = None;
            }
            (None, false) => {}
        }
        self.capacity = Some(capacity);
        kept
    }

    /// One step on an accepted telemetry sample `t` with the mission's `u_nom` and the peers
    /// in view (their `T_a` aged to `now`).
    pub fn step(
        &mut self,
        now: f64,
        t: &Telemetry,
        u_nom: Vec2,
        peers: &[PeerView<'_>],
        capacity: FleetCapacity,
    ) -> Decision {
        let position = Vec2::new(t.position[0], t.position[1]);
        let dt = self.last.as_ref().map_or(self.first_dt, |l| {
            (t.stamp - l.stamp).clamp(1e-6, self.max_dt)
        });
        let voltage = match t.voltage {
            Some(v) => self.estimate_battery(dt, v),
            None => self.own.voltage,
        };
        self.own.position = position;
        self.own.voltage = voltage;
        if self.estimator.is_some() {
            // Every robot's cycle matched to the neediest's (Agent::set_fleet_discharge).
            let d = capacity.neediest_discharge;
            let cycle = ExponentialBattery::new(d.v0, d.k_b, d.k_e)
                .ok()
                .map(|b| b.full_discharge_time(d.v_lb + self.params.v_lb_margin));
            self.agent.set_fleet_discharge(cycle);
        }
        let delta_t = self.separation(now, capacity);
        let state = self.own;
        let t0 = Instant::now();
        let result = self.agent.step(&StepInput {
            state,
            peers,
            u_nom,
            dt,
            delta_t: Some(delta_t),
        });
        let step_us = t0.elapsed().as_secs_f64() * 1e6;
        let (command, mode, out, v_m) = match result {
            Ok(out) => {
                let mode = self.mode_of(now, &out, position, voltage);
                self.phase_change(&out, voltage);
                let v_m = if out.diagnostics.action == Action::Filtered {
                    state.v_m
                } else {
                    out.v_m
                };
                self.own.v_m = out.v_m;
                self.own.phase = out.phase;
                (out.command, mode, Some(out), v_m)
            }
            Err(e) => {
                self.step_errors += 1;
                if homeward_transport::logging::worth_logging(self.step_errors) {
                    tracing::error!(error = %e, count = self.step_errors, "step refused its input; straight return");
                }
                // Never repeat an old command: the straight return is always safe (Theorem 4).
                let ret = self
                    .params
                    .station
                    .straight_return(position, self.params.fallback_speed());
                (ret, CommandMode::FallbackReturn, None, state.v_m)
            }
        };
        let t_a = self.params.battery.arrival_time(voltage, v_m);
        self.last = Some(LastStep {
            stamp: t.stamp,
            position,
            voltage,
            v_m,
            t_a,
            out,
            command,
            mode,
        });
        Decision {
            command,
            mode,
            step_us,
        }
    }

    /// The command mode of a step, counting and logging fallbacks.
    fn mode_of(&mut self, now: f64, out: &StepOutput, position: Vec2, voltage: f64) -> CommandMode {
        let d = &out.diagnostics;
        let mode = match (d.action, d.resolution) {
            (Action::Hold, _) => CommandMode::Hold,
            (Action::Leave, _) | (_, Some(Resolution::PassedThrough)) => CommandMode::Passed,
            (_, Some(Resolution::Fallback { reason })) => {
                self.fallbacks += 1;
                if reason == FallbackReason::ShortOfEnergy {
                    self.short_of_energy += 1;
                }
                if self.fallback_since.is_none() {
                    self.fallback_since = Some(now);
                    let p = &self.params;
                    let at_v_r = p.arrival_voltage(voltage, d.distance, p.v_r);
                    tracing::error!(
                        reason = ?reason,
                        voltage,
                        v_lb = p.v_lb,
                        distance = d.distance,
                        arrival_voltage_at_v_r = at_v_r,
                        shortfall = p.v_lb - at_v_r,
                        speed = p.fallback_speed(),
                        arrival_voltage = d.arrival_voltage,
                        x = position.x,
                        y = position.y,
                        "FALLBACK: straight return to the station at the fastest admissible speed"
                    );
                }
                return CommandMode::FallbackReturn;
            }
            _ => CommandMode::Filtered,
        };
        if let Some(since) = self.fallback_since.take() {
            tracing::warn!(since, voltage, "fallback over: the filter decides again");
        }
        mode
    }

    fn phase_change(&mut self, out: &StepOutput, voltage: f64) {
        let from = self.own.phase;
        if from == out.phase {
            return;
        }
        match (from, out.phase) {
            (_, Phase::Charging) => self.arrivals += 1,
            (Phase::Charging, _) => self.charges += 1,
            _ => {}
        }
        tracing::info!(from = ?from, to = ?out.phase, v = voltage, v_m = out.v_m, "phase change");
    }

    /// s, how long the robot can stand still where it was last seen before `h_s` reaches 0:
    /// the time (5.20) until `V` falls to `V_m + Γ(D)`. `None` if unknown or already short.
    pub fn standstill_budget(&self) -> Option<f64> {
        let l = self.last.as_ref()?;
        let p = &self.params;
        let d = p.station.distance(l.position);
        let target = self.own.v_m + p.battery.return_voltage(d, p.station.radius, p.v_r);
        (d > p.station.radius && target > p.battery.floor() && target < l.voltage)
            .then(|| p.battery.arrival_time(l.voltage, target))
    }

    /// The estimate as of the last step: stamped with the telemetry it used, `t_a` exactly
    /// (5.20) of the published voltage and `V_m`, so that peers can check it.
    pub fn estimate(&self, robot: &RobotId, incarnation: u64, seq: u64) -> Option<Estimate> {
        let l = self.last.as_ref()?;
        Some(Estimate {
            robot: robot.clone(),
            seq,
            incarnation,
            stamp: l.stamp.max(0.0),
            position: [l.position.x, l.position.y],
            voltage: l.voltage,
            v_m: l.v_m,
            t_a: l.t_a,
            phase: self.own.phase,
            discharge: self.discharge().into(),
        })
    }

    /// s (fleet), charging time `T_ch` at the station.
    pub fn t_ch(&self) -> f64 {
        self.t_ch
    }
}
