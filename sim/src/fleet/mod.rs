//! The lockstep fleet: `N` robots, each running the agent step ([`homeward_common::agent::Agent`]) at the
//! control period over a body, a true battery and the dock, with missions and gossip.
//!
//! Every step, in order: measure voltages, publish and deliver estimates, compute every
//! robot's nominal command from the same snapshot, run every agent step, then advance every
//! plant by `dt`. Randomness comes from ChaCha8 streams derived from the seed (placement,
//! noise, gossip, one per robot's mission), so a seed fixes the run bit for bit.

use super::gossip::{Estimate, Gossip};
use super::mission::{random_point, Mission, Obstacle, WorldView};
use super::plant::{BatteryPlant, Body, Dock, Kinematics};
use super::scenario::{Scenario, ScenarioError};
use homeward_common::agent::{
    Agent, AgentParams, OwnState, PeerView, Relaxation, StepError, StepInput,
};
use homeward_common::battery::ExponentialBattery;
use homeward_common::capacity::{exponential_delta_t_cr, separation_kept};
use homeward_common::estimator::BatteryEstimator;
use homeward_common::filter::Resolution;
use homeward_common::occupancy::{ArrivalTracker, OccupancyConfig, OccupancyEvent, Separation};
use homeward_common::wire::Phase;
use homeward_common::Vec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::io::Write;

mod summary;

pub use summary::*;

/// Why a run could not be carried out.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("invalid scenario: {0}")]
    Scenario(#[from] ScenarioError),
    #[error("robot {robot} at t = {time} s: {source}")]
    Step {
        robot: usize,
        time: f64,
        #[source]
        source: StepError,
    },
    #[error("mission of robot {robot}: {source}")]
    Mission {
        robot: usize,
        #[source]
        source: super::mission::MissionError,
    },
    #[error("could not place {what} in the arena after {attempts} attempts: the arena is too crowded (fewer robots/obstacles or a smaller `initial_spacing`/`clearance`)")]
    Placement { what: &'static str, attempts: u32 },
    #[error("writing the time series failed: {0}")]
    Io(#[from] std::io::Error),
}

struct Robot {
    agent: Agent,
    body: Body,
    battery: BatteryPlant,
    dock: Dock,
    state: OwnState,
    /// Last measured voltage.
    measured: f64,
    /// The online battery estimator, when the scenario enables it.
    estimator: Option<BatteryEstimator>,
    /// m/s, the speed commanded in the last step (the load the measured voltage sags with).
    load: f64,
    /// Last step's diagnostics for the record.
    h_s: Option<f64>,
    h_c: f64,
    t_a: f64,
}

/// A fleet ready to run.
pub struct Fleet {
    scenario: Scenario,
    seed: u64,
    ids: Vec<String>,
    robots: Vec<Robot>,
    mission: Mission,
    obstacles: Vec<Obstacle>,
    gossip: Gossip,
    noise: ChaCha8Rng,
    tracker: ArrivalTracker,
    events: Vec<OccupancyEvent>,
    time: f64,
    steps: u64,
    summary: RunSummary,
    // Scratch.
    positions: Vec<Vec2>,
    headings: Vec<Option<f64>>,
    charging: Vec<bool>,
    nominal: Vec<Vec2>,
    commands: Vec<Vec2>,
}

const PLACEMENT_ATTEMPTS: u32 = 100_000;

fn stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

fn place_obstacles(s: &Scenario, rng: &mut ChaCha8Rng) -> Result<Vec<Obstacle>, SimError> {
    let o = s.obstacles;
    let center = s.charging_station().center;
    let keep_out = s.mission.station.delta_safe + o.radius + o.clearance;
    let mut out: Vec<Obstacle> = Vec::with_capacity(o.count);
    let mut attempts = 0;
    while out.len() < o.count {
        attempts += 1;
        if attempts > PLACEMENT_ATTEMPTS {
            return Err(SimError::Placement {
                what: "the obstacles",
                attempts,
            });
        }
        let p = random_point(rng, &s.arena, center, keep_out, o.radius + o.clearance);
        if out
            .iter()
            .all(|q| (q.center() - p).norm() >= 2.0 * o.radius + o.clearance)
        {
            out.push(Obstacle {
                center: [p.x, p.y],
                radius: o.radius,
            });
        }
    }
    Ok(out)
}

fn place_robots(
    s: &Scenario,
    obstacles: &[Obstacle],
    rng: &mut ChaCha8Rng,
) -> Result<Vec<(Vec2, f64)>, SimError> {
    let center = s.charging_station().center;
    let keep_out = s.mission.station.delta_safe + 0.1;
    let margin = s.body.radius + 0.1;
    let mut out: Vec<(Vec2, f64)> = Vec::with_capacity(s.robots);
    let mut attempts = 0;
    while out.len() < s.robots {
        attempts += 1;
        if attempts > PLACEMENT_ATTEMPTS {
            return Err(SimError::Placement {
                what: "the robots",
                attempts,
            });
        }
        let p = random_point(rng, &s.arena, center, keep_out, margin);
        let heading = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
        let clear = out
            .iter()
            .all(|(q, _)| (q - p).norm() >= s.body.initial_spacing)
            && obstacles
                .iter()
                .all(|o| (o.center() - p).norm() >= o.radius + margin);
        if clear {
            out.push((p, heading));
        }
    }
    Ok(out)
}

/// Where and with what one robot of a fleet starts.
struct RobotStart {
    id: String,
    position: Vec2,
    heading: f64,
    truth: ExponentialBattery,
    v_m: f64,
}

impl Robot {
    /// Robot `k` of scenario `s`: its agent with `params`, its body at the start pose, a full
    /// true battery, the estimator if the scenario has one.
    fn start(
        s: &Scenario,
        params: &AgentParams,
        k: usize,
        start: RobotStart,
    ) -> Result<Self, SimError> {
        let step_error = |source| SimError::Step {
            robot: k,
            time: 0.0,
            source,
        };
        let mut agent = Agent::new(start.id, params.clone()).map_err(step_error)?;
        if s.estimator.enabled {
            agent
                .set_spacing_guard(s.estimator.spacing_guard)
                .map_err(step_error)?;
        }
        let heading = match s.body.kinematics {
            Kinematics::SingleIntegrator => 0.0,
            Kinematics::Unicycle { .. } | Kinematics::DifferentialDrive { .. } => start.heading,
        };
        let battery = BatteryPlant::full(start.truth, s.truth.noise_std);
        let estimator = s
            .estimator
            .enabled
            .then(|| BatteryEstimator::new(s.estimator, params.battery, params.v_lb))
            .transpose()
            .map_err(|e| step_error(e.into()))?;
        let mut body = Body::new(start.position, heading, s.body.kinematics, s.agent.u_max);
        body.recharge(battery.voltage);
        Ok(Robot {
            agent,
            body,
            measured: battery.voltage,
            estimator,
            load: 0.0,
            battery,
            dock: Dock::Free,
            state: OwnState {
                position: start.position,
                voltage: start.truth.v0(),
                v_m: start.v_m,
                phase: Phase::Mission,
            },
            h_s: None,
            h_c: f64::NAN,
            t_a: f64::NAN,
        })
    }
}

impl Fleet {
    /// Build the fleet of `scenario` for `seed`. The scenario is validated; the capacity check
    /// is the caller's (a campaign may study infeasible `δ_t` on purpose).
    pub fn new(scenario: &Scenario, seed: u64) -> Result<Self, SimError> {
        scenario.validate()?;
        let s = scenario.clone();
        let mut params = s.agent_params()?;
        let truths = s.truths(&mut stream(seed, 3))?;
        let delta_t_cr_true = if s.delta_t_true_share > 0.0 {
            let cr = s.true_delta_t_cr(&truths)?;
            params.delta_t = s.delta_t_true_share * cr;
            Some(cr)
        } else {
            None
        };
        let delta_t = params.delta_t;
        let mut placement = stream(seed, 0);
        let obstacles = place_obstacles(&s, &mut placement)?;
        let poses = place_robots(&s, &obstacles, &mut placement)?;
        let n = s.robots;
        let ids: Vec<String> = (0..n).map(|k| format!("r{k}")).collect();
        let initial_v_m = s.initial_v_ms()?;
        let mut robots = Vec::with_capacity(n);
        for (k, &(p, heading)) in poses.iter().enumerate() {
            let start = RobotStart {
                id: ids[k].clone(),
                position: p,
                heading,
                truth: truths[k],
                v_m: initial_v_m[k],
            };
            robots.push(Robot::start(&s, &params, k, start)?);
        }
        let station = s.charging_station();
        let mission = Mission::new(
            s.mission.clone(),
            n,
            s.arena,
            station.center,
            station.radius,
            s.agent.u_max,
            seed,
        )
        .map_err(|source| SimError::Mission { robot: 0, source })?;
        let delta_t_cr = s.capacity()?.delta_t_cr();
        let summary = RunSummary {
            scenario: s.name.clone(),
            seed,
            robots: n,
            delta_t,
            delta_t_cr,
            delta_t_cr_true,
            charges: vec![0; n],
            obstacles: obstacles.clone(),
            ..RunSummary::default()
        };
        Ok(Self {
            tracker: ArrivalTracker::new(OccupancyConfig::new(station.radius, delta_t)),
            gossip: Gossip::new(s.gossip, n, stream(seed, 2)),
            noise: stream(seed, 1),
            seed,
            ids,
            robots,
            mission,
            obstacles,
            events: Vec::new(),
            time: 0.0,
            steps: 0,
            summary,
            positions: vec![Vec2::zeros(); n],
            headings: vec![None; n],
            charging: vec![false; n],
            nominal: vec![Vec2::zeros(); n],
            commands: vec![Vec2::zeros(); n],
            scenario: s,
        })
    }

    pub fn time(&self) -> f64 {
        self.time
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Position (m) and true voltage (V) of every robot.
    pub fn robots(&self) -> impl Iterator<Item = (Vec2, f64)> + '_ {
        self.robots
            .iter()
            .map(|r| (r.body.position, r.battery.voltage))
    }

    /// Fewest charges completed by any robot.
    pub fn cycles(&self) -> u32 {
        self.summary.charges.iter().copied().min().unwrap_or(0)
    }

    /// One control step of the whole fleet.
    pub fn step(&mut self) -> Result<(), SimError> {
        let (now, dt) = (self.time, self.scenario.dt);
        self.measure_and_publish(now, dt);
        self.nominal_commands(now, dt)?;
        let (delta_t, cycle) = self.fleet_agreement();
        self.step_agents(now, dt, delta_t, cycle)?;
        let t1 = now + dt;
        self.advance_plants(t1, dt);
        self.events.clear();
        self.record_robot_distances();
        self.time = t1;
        self.steps += 1;
        Ok(())
    }

    /// Every robot measures its battery (through its estimator when it has one) and gossips
    /// its arrival estimate; the gossip delivers what is due.
    fn measure_and_publish(&mut self, now: f64, dt: f64) {
        let sag = self.scenario.truth.sag;
        for (k, r) in self.robots.iter_mut().enumerate() {
            r.measured = r.battery.measure(&mut self.noise) - sag * r.load;
            r.state.voltage = r.measured;
            if let Some(e) = r.estimator.as_mut() {
                // At the station the agent decides on the raw reading whether it is charged;
                // the fit takes the discharge from the moment the agent leaves.
                let discharging = r.state.phase != Phase::Charging;
                let reading = e.observe(dt, r.measured, r.load, discharging);
                r.state.voltage = reading.voltage;
                // A model the agent refuses (it cannot be: the estimator keeps the floor
                // below V_lb and V0 configured) leaves the last one in force.
                let _ = r.agent.set_battery(reading.model);
                let _ = r.agent.set_reserve(Some(reading.reserve));
            }
            r.state.position = r.body.position;
            let t_a = r.agent.arrival_time(r.state.voltage, r.state.v_m);
            self.gossip.publish(
                k,
                Estimate {
                    sent: now,
                    t_a,
                    phase: r.state.phase,
                },
            );
            self.positions[k] = r.body.position;
            self.headings[k] = match r.body.kinematics {
                Kinematics::SingleIntegrator => None,
                Kinematics::Unicycle { .. } | Kinematics::DifferentialDrive { .. } => {
                    Some(r.body.heading)
                }
            };
            self.charging[k] = r.dock != Dock::Free;
        }
        self.gossip.deliver(now);
    }

    /// The mission's nominal commands, all from one snapshot of the fleet.
    fn nominal_commands(&mut self, now: f64, dt: f64) -> Result<(), SimError> {
        let n = self.robots.len();
        let world = WorldView {
            time: now,
            dt,
            positions: &self.positions,
            headings: &self.headings,
            charging: &self.charging,
            obstacles: &self.obstacles,
        };
        for k in 0..n {
            self.nominal[k] = self
                .mission
                .nominal(k, &world)
                .map_err(|source| SimError::Mission { robot: k, source })?;
        }
        Ok(())
    }

    /// With the estimator the models change: the separation they can keep (as each agent
    /// daemon computes it from its peers' gossiped models; here from every robot's, without
    /// gossip's delay) and the cycle every robot matches on entering the station, the
    /// neediest robot's discharge from V0 to its V_m floor.
    fn fleet_agreement(&self) -> (Option<f64>, Option<f64>) {
        if self.scenario.estimator.enabled {
            let v_lb = self.scenario.battery.v_lb;
            let (mut fastest, mut cycle) = (f64::INFINITY, f64::INFINITY);
            for r in &self.robots {
                let p = r.agent.params();
                fastest = fastest.min(p.battery.full_discharge_time(v_lb));
                cycle = cycle.min(p.battery.full_discharge_time(p.v_m_floor()));
            }
            let robots = u32::try_from(self.robots.len()).unwrap_or(u32::MAX);
            let cr = exponential_delta_t_cr(fastest, self.scenario.station.t_ch, robots);
            (Some(separation_kept(self.summary.delta_t, cr)), Some(cycle))
        } else {
            (None, None)
        }
    }

    /// Every agent steps on its peers' estimates (the separation `delta_t` and the fleet's
    /// cycle `cycle` when the estimator is on); the summary counts what the filter did.
    fn step_agents(
        &mut self,
        now: f64,
        dt: f64,
        delta_t: Option<f64>,
        cycle: Option<f64>,
    ) -> Result<(), SimError> {
        let n = self.robots.len();
        let steady = self.cycles() >= 1;
        let mut peers: Vec<PeerView<'_>> = Vec::with_capacity(n);
        let mut min_h_c = f64::INFINITY;
        for k in 0..n {
            peers.clear();
            peers.extend(self.gossip.view(k, now).map(|(j, t_a, phase)| PeerView {
                id: self.ids[j].as_str(),
                t_a,
                phase,
            }));
            let r = &mut self.robots[k];
            if cycle.is_some() {
                r.agent.set_fleet_discharge(cycle);
            }
            let out = r
                .agent
                .step(&StepInput {
                    state: r.state,
                    peers: &peers,
                    u_nom: self.nominal[k],
                    dt,
                    delta_t,
                })
                .map_err(|source| SimError::Step {
                    robot: k,
                    time: now,
                    source,
                })?;
            let d = &out.diagnostics;
            match d.resolution {
                Some(Resolution::Fallback { .. }) => self.summary.fallbacks += 1,
                Some(Resolution::Modified) => self.summary.modified += 1,
                _ => {}
            }
            let stage = match d.relaxation {
                Relaxation::None => None,
                Relaxation::Balanced => Some(0),
                Relaxation::Coordination => Some(1),
                Relaxation::UpperGuard => Some(2),
            };
            if let Some(stage) = stage {
                self.summary.relaxations += 1;
                self.summary.relaxation_stages[stage] += 1;
                if out.phase == Phase::Returning {
                    self.summary.relaxations_returning += 1;
                }
            }
            r.h_s = d.h_s;
            r.h_c = d.h_c;
            r.t_a = out.t_a;
            if out.phase != Phase::Charging {
                min_h_c = min_h_c.min(d.h_c);
            }
            r.state.v_m = out.v_m;
            r.state.phase = out.phase;
            self.commands[k] = out.command;
        }
        if steady && min_h_c.is_finite() {
            let m = self
                .summary
                .min_h_c_steady
                .map_or(min_h_c, |x| x.min(min_h_c));
            self.summary.min_h_c_steady = Some(m);
        }
        Ok(())
    }

    /// The plants move (walls and obstacles are solid), discharge or charge, dock; the
    /// summary records arrivals, charges and the voltage margin at `t1`.
    fn advance_plants(&mut self, t1: f64, dt: f64) {
        let t_ch = self.scenario.station.t_ch;
        let station = self.scenario.charging_station();
        let v_lb = self.scenario.battery.v_lb;
        let arena = self.scenario.arena;
        let body_radius = self.scenario.body.radius;
        for k in 0..self.robots.len() {
            let r = &mut self.robots[k];
            let v_m_before = r.state.v_m;
            r.body.advance(self.commands[k], dt);
            // Walls and obstacles are solid: push the body back out.
            let mut p = arena.clamp(r.body.position, body_radius);
            for o in &self.obstacles {
                let c = o.center();
                let rr = o.radius + body_radius;
                let off = p - c;
                let dist = off.norm();
                if dist < rr {
                    p = if dist > 1e-12 {
                        c + off * (rr / dist)
                    } else {
                        c + Vec2::new(rr, 0.0)
                    };
                }
            }
            r.body.place(p);
            // Docked robots run on the station's power: no discharge while held.
            if !r.dock.holding() {
                r.battery.discharge_with(&r.body, dt);
            }
            let inside = station.contains(p);
            let was_free = r.dock == Dock::Free;
            r.load = self.commands[k].norm();
            if r.dock.update(t1, inside, t_ch) {
                r.battery.swap();
                r.body.recharge(r.battery.voltage);
                r.battery.age(self.scenario.truth.ageing);
                self.summary.charges[k] += 1;
            }
            if was_free && r.dock.holding() {
                self.summary.arrivals.push(Arrival {
                    t: t1,
                    robot: k,
                    voltage: r.battery.voltage,
                    v_m: v_m_before,
                });
            }
            let margin = r.battery.voltage - v_lb;
            if margin < self.summary.min_voltage_margin {
                self.summary.min_voltage_margin = margin;
            }
            if margin < 0.0 {
                self.summary.voltage_violation_steps += 1;
            }
            self.tracker
                .observe(t1, &self.ids[k], station.distance(p), &mut self.events);
        }
    }

    /// The closest two free robots came.
    fn record_robot_distances(&mut self) {
        let n = self.robots.len();
        self.events.clear();
        for i in 0..n {
            if self.robots[i].dock != Dock::Free {
                continue;
            }
            for j in (i + 1)..n {
                if self.robots[j].dock != Dock::Free {
                    continue;
                }
                let d = (self.robots[i].body.position - self.robots[j].body.position).norm();
                if d < self.summary.min_robot_distance {
                    self.summary.min_robot_distance = d;
                }
            }
        }
    }

    fn csv_header(&self, out: &mut dyn Write) -> std::io::Result<()> {
        write!(out, "time")?;
        for k in 0..self.robots.len() {
            write!(
                out,
                ",x_{k},y_{k},v_{k},v_m_{k},t_a_{k},phase_{k},h_s_{k},h_c_{k}"
            )?;
        }
        writeln!(out)
    }

    fn csv_row(&self, out: &mut dyn Write) -> std::io::Result<()> {
        write!(out, "{:.1}", self.time)?;
        for r in &self.robots {
            let phase = match r.state.phase {
                Phase::Mission => "mission",
                Phase::Returning => "returning",
                Phase::Charging => "charging",
            };
            write!(
                out,
                ",{:.4},{:.4},{:.6},{:.6},{:.3},{phase},",
                r.body.position.x, r.body.position.y, r.battery.voltage, r.state.v_m, r.t_a
            )?;
            if let Some(h) = r.h_s {
                write!(out, "{h:.6}")?;
            }
            write!(out, ",{:.6}", r.h_c)?;
        }
        writeln!(out)
    }

    fn sample(&self, series: &mut Series) {
        let station = self.scenario.charging_station();
        series.time.push(self.time);
        let mut min_h_c = f64::INFINITY;
        for (k, r) in self.robots.iter().enumerate() {
            series.voltage[k].push(r.battery.voltage);
            series.v_m[k].push(r.state.v_m);
            series.distance[k].push(station.distance(r.body.position));
            if r.state.phase != Phase::Charging && r.h_c.is_finite() {
                min_h_c = min_h_c.min(r.h_c);
            }
        }
        series.min_h_c.push(if min_h_c.is_finite() {
            min_h_c
        } else {
            f64::NAN
        });
    }

    /// Run until every robot has completed the scenario's cycles (or the time cap), writing
    /// the CSV time series to `csv` (every `record_period`) and keeping the in-memory series
    /// when `keep_series`. `progress` is called about once per simulated minute with the time.
    pub fn run(
        mut self,
        mut csv: Option<&mut dyn Write>,
        keep_series: bool,
        progress: &mut dyn FnMut(f64, u32),
    ) -> Result<(RunSummary, Option<Series>), SimError> {
        let cap = self.scenario.time_cap()?;
        let dt = self.scenario.dt;
        let period = self.scenario.record_period;
        let every = if period > 0.0 {
            ((period / dt).round() as u64).max(1)
        } else {
            ((1.0 / dt).round() as u64).max(1)
        };
        let progress_every = ((60.0 / dt).round() as u64).max(1);
        let n = self.robots.len();
        let mut series = keep_series.then(|| Series {
            voltage: vec![Vec::new(); n],
            v_m: vec![Vec::new(); n],
            distance: vec![Vec::new(); n],
            v_lb: self.scenario.battery.v_lb,
            ..Series::default()
        });
        if period > 0.0 {
            if let Some(w) = csv.as_deref_mut() {
                self.csv_header(w)?;
            }
        }
        let target = self.scenario.cycles;
        while self.time < cap - 1e-9 && self.cycles() < target {
            self.step()?;
            if self.steps.is_multiple_of(every) {
                if period > 0.0 {
                    if let Some(w) = csv.as_deref_mut() {
                        self.csv_row(w)?;
                    }
                }
                if let Some(s) = series.as_mut() {
                    self.sample(s);
                }
            }
            if self.steps.is_multiple_of(progress_every) {
                progress(self.time, self.cycles());
            }
        }
        Ok((self.finish(), series))
    }

    fn finish(mut self) -> RunSummary {
        let mut s = std::mem::take(&mut self.summary);
        s.duration = self.time;
        s.steps = self.steps;
        s.robot_steps = self.steps * self.robots.len() as u64;
        s.cycles = s.charges.iter().copied().min().unwrap_or(0);
        s.completed = s.cycles >= self.scenario.cycles;
        s.voltage_violation = s.voltage_violation_steps > 0;
        s.separations = self.tracker.separations().to_vec();
        s.separation_errors = self.tracker.steady_errors().collect();
        s.min_separation_error = s.separation_errors.iter().copied().min_by(f64::total_cmp);
        s.late_separation_errors = late_errors(&s.arrivals, &s.separations, &self.ids);
        s.station_overlaps = self.tracker.overlaps();
        s.queueing = self.tracker.queueing();
        let m = self.mission.stats();
        s.mission_modified = m.modified;
        s.mission_relaxed = m.relaxed;
        s.mission_fallbacks = m.fallbacks;
        let _ = self.seed;
        s
    }
}
