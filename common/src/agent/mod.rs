//! The FW1 agent step: one pure function from the robot's state, its peers' aged arrival
//! estimates and the mission's nominal velocity to the safe command and the new `V_m`.
//!
//! The simulator, the daemon and the tests all run this exact code. It never reads a clock:
//! peers' `T_a` are aged to "now" by the caller (`T_a(now) = t_a − (now − stamp)`) and `dt` is passed in.

use crate::battery::ExponentialBattery;
use crate::cbf::{
    compose, energy_barrier, lower_bound_barrier, pair_barrier, shared_slack, upper_bound_barrier,
    Barrier, Composition, TieBreak,
};
use crate::filter::{
    FallbackReason, FilterOutcome, FilterSettings, Objective, Resolution, Row, RowClass,
    SafetyFilter, SolveReport, SpeedLimit,
};
use crate::wire::Phase;
use crate::Vec2;
use serde::{Deserialize, Serialize};

mod params;

use crate::check::{finite, non_negative, positive};
pub use params::{table_5_1_params, AgentParams, Gains, StepError};

/// The robot's own state at the start of the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OwnState {
    /// m, position.
    pub position: Vec2,
    /// V, measured battery voltage.
    pub voltage: f64,
    /// V, current target arrival voltage `V_m`.
    pub v_m: f64,
    /// The phase the previous step returned (or `Mission` at start).
    pub phase: Phase,
}

/// A peer as the step sees it: its arrival time aged to now, and its phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeerView<'a> {
    pub id: &'a str,
    /// s, `T_aj(now) = T_aj,reported − (now − t_reported)`. For a charging peer, its arrival:
    /// `t_arrived − now` (≤ 0), with `t_arrived` no earlier than the true arrival (the stamp of
    /// its first charging estimate seen); positive when that arrival was not seen.
    pub t_a: f64,
    pub phase: Phase,
}

/// Whether a peer takes part in the spacing (5.26): every peer out of the station, and one
/// that arrived less than `δ_t` ago, so that the next robot keeps `δ_t` from that arrival.
/// The thesis leaves charging robots out; then the robot next in line can be pushed closer
/// than `δ_t` to the one that has just arrived by those behind it, and with robots whose
/// cycles differ that shortfall travels down the line instead of closing.
fn counts_for_spacing(peer: &PeerView<'_>, delta_t: f64) -> bool {
    peer.phase != Phase::Charging || (peer.t_a <= 0.0 && -peer.t_a < delta_t)
}

/// One step's inputs.
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    pub state: OwnState,
    pub peers: &'a [PeerView<'a>],
    /// m/s, the mission's nominal velocity.
    pub u_nom: Vec2,
    /// s, time until the next step (integrates `V̇_m = η`).
    pub dt: f64,
    /// s, the separation `δ_t` to keep this step; `None` keeps [`AgentParams::delta_t`]. The
    /// daemon lowers it to what the robots in view can keep when the station is over capacity.
    pub delta_t: Option<f64>,
}

/// What the step decided and why.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    /// m/s, the safe velocity command.
    pub command: Vec2,
    /// V, `V_m` for the next step.
    pub v_m: f64,
    /// V/s, the chosen `η`.
    pub eta: f64,
    pub phase: Phase,
    /// s, own arrival time (5.20) at the start of the step, with the (possibly jumped) `V_m`.
    pub t_a: f64,
    pub diagnostics: Diagnostics,
}

/// Which rows the filter was given, and which it relaxed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Relaxation {
    /// Nothing dropped.
    None,
    /// The composition (5.33) had no solution (a robot squeezed between peers, or pushed
    /// against a `V_m` bound): every pairwise condition (5.26), each with its own `h`, was
    /// relaxed by the least common slack that makes them feasible
    /// ([`shared_slack`](crate::cbf::shared_slack)).
    Balanced,
    /// The pairwise coordination rows were dropped (the `V_m` bounds kept).
    Coordination,
    /// Coordination and the `V_m` upper guard were dropped (the energy row and the floor
    /// `h_L` remained: they are never dropped).
    UpperGuard,
}

/// How the command was produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    /// Outside the station, through the safety filter.
    Filtered,
    /// Inside the station, charging: hold still.
    Hold,
    /// Inside the station, charged: the mission's command passes (it leaves).
    Leave,
}

/// Every barrier value, the active set and the solver's report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    pub action: Action,
    /// m, distance to the station centre.
    pub distance: f64,
    /// `h_s`; `None` inside the station.
    pub h_s: Option<f64>,
    /// The drain bound's `h_d` (A.18), when one is set; `None` inside the station.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub h_drain: Option<f64>,
    /// `h_L`, `h_U`.
    pub h_l: f64,
    pub h_u: f64,
    /// The min-composed `h_ci` (5.32).
    pub h_c: f64,
    /// The smallest pairwise `h_cij`, and with which peer; `None` without peers in `N'`.
    pub h_c_pair_min: Option<f64>,
    pub nearest_peer: Option<String>,
    /// Peers in `N'_i` (outside the station).
    pub peers_considered: usize,
    /// Members of the ε set: pairwise rows, and whether `h_L`/`h_U` are in it.
    pub active_pairs: usize,
    pub active_lower: bool,
    pub active_upper: bool,
    /// The energy row holds with equality at the command (it shapes the command).
    pub energy_binding: bool,
    /// Filter outcome; `None` inside the station.
    pub resolution: Option<Resolution>,
    pub relaxation: Relaxation,
    pub last_solve: Option<SolveReport>,
    pub solves: u8,
    pub iterations: u32,
    /// s, the separation kept this step (the configured `δ_t`, or less when over capacity).
    pub delta_t: f64,
    /// V, with a fallback: the model's voltage on arrival by the straight return it commands.
    pub arrival_voltage: Option<f64>,
}

/// The barriers of one step outside the station: `h_s` (5.7), `h_L` (5.28), `h_U`, and the
/// drain bound's `h_d` (A.18) when one is set.
#[derive(Debug, Clone, Copy)]
struct Barriers {
    energy: Barrier,
    drain: Option<Barrier>,
    lower: Barrier,
    upper: Barrier,
}

/// What [`Agent::assemble`] found out about the composition, for the diagnostics.
#[derive(Debug, Clone)]
struct Assembly {
    comp: Composition,
    /// The `η` the floor's level and the upper guard leave, for the balanced stage.
    eta_range: (f64, f64),
    nearest: Option<(f64, String)>,
    considered: usize,
    active_pairs: usize,
    active_lower: bool,
    active_upper: bool,
}

/// V, `battery`'s voltage on reaching the region's edge from distance `d` on the straight
/// return at `speed` ([`AgentParams::arrival_voltage`] with another model).
fn arrival_voltage(
    battery: &ExponentialBattery,
    p: &AgentParams,
    v: f64,
    d: f64,
    speed: f64,
) -> f64 {
    battery.discharge(v, (d - p.station.radius).max(0.0) / speed)
}

/// What the energy row (5.31) and the short-of-energy test use when they differ from the
/// arrival-time model: the online estimator's conservative side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reserve {
    /// The conservative model.
    pub battery: ExponentialBattery,
    /// V, subtracted from the (estimated) voltage: the bound the estimate is known within.
    pub voltage_margin: f64,
    /// V, the raw reading the estimate came from. The drain bound takes the lower of it and
    /// the estimate less its margin: the bound is on the pack's measured voltage, and an
    /// estimate that follows a model of another shape can lag above it (docs/drive.md).
    pub measured: Option<f64>,
}

impl Reserve {
    /// V, what the model's energy row reads: `voltage` (the estimate) less its margin.
    fn safe_voltage(&self, voltage: f64) -> f64 {
        voltage - self.voltage_margin
    }

    /// V, what the drain bound reads: the lower of [`Self::safe_voltage`] and the raw reading.
    fn drain_voltage(&self, voltage: f64) -> f64 {
        let v = self.safe_voltage(voltage);
        self.measured.map_or(v, |m| m.min(v))
    }

    /// V, the lowest voltage on reaching the region's edge from distance `d` on the straight
    /// return at `speed`: by this reserve's model, and by the drain bound when one is set.
    fn lowest_arrival(&self, p: &AgentParams, voltage: f64, d: f64, speed: f64) -> f64 {
        let by_model = arrival_voltage(&self.battery, p, self.safe_voltage(voltage), d, speed);
        p.drain_bound.map_or(by_model, |b| {
            by_model.min(b.arrival_voltage(&p.station, self.drain_voltage(voltage), d, speed))
        })
    }
}

/// The FW1 safety layer of one robot, with reusable scratch space.
#[derive(Debug, Clone)]
pub struct Agent {
    id: String,
    params: AgentParams,
    /// The model of the energy row (5.31) and the short-of-energy test when it differs from
    /// `params.battery` (which predicts arrival times): the online estimator's conservative
    /// side, while the arrival times use its best fit.
    reserve: Option<Reserve>,
    /// s, the fleet's shortest discharge from `V0` to a `V_m` floor, when known: the `V_m` jump
    /// on entering the station targets it (see [`Agent::set_fleet_discharge`]).
    fleet_discharge: Option<f64>,
    /// Share of `δ_t` added to the separation the pairwise barriers keep
    /// ([`Agent::set_spacing_guard`]).
    spacing_guard: f64,
    filter: SafetyFilter,
    rows: Vec<Row>,
    /// The step's pairwise barriers `h_cij` (members of (5.32) with `h_L`, `h_U`; stage 1's
    /// rows).
    pairs: Vec<Barrier>,
    objective: Option<Objective>,
    /// Charged during this visit to the station: the robot is leaving. Latched until it is
    /// outside, because a real pack sags as soon as the motors draw current, and a dip below
    /// `V0 − charged_tolerance` must not hold a robot in a station that no longer charges it.
    charged: bool,
}

/// Relaxation stages (bit `s` of a row's mask: the row is in stage `s`). Stage 0 is the full
/// problem; stage 1 balances the pairwise rows with a shared slack ([`Relaxation::Balanced`]);
/// stage 2 drops them; stage 3 also drops the upper guard `h_U`. The energy row (5.31) and
/// the floor on `V_m` are in every stage: coordination is the only thing ever given up
/// (docs/energy-guarantee.md).
const EVERY_STAGE: u8 = 0b1111;
const STAGES: u8 = 4;
const BALANCED: u8 = 0b0010;

impl Agent {
    /// A validated agent for robot `id`.
    pub fn new(id: impl Into<String>, params: AgentParams) -> Result<Self, StepError> {
        params.validate()?;
        Ok(Self {
            id: id.into(),
            params,
            reserve: None,
            fleet_discharge: None,
            spacing_guard: 0.0,
            filter: SafetyFilter::new(FilterSettings::default()),
            rows: Vec::with_capacity(16),
            pairs: Vec::with_capacity(16),
            objective: None,
            charged: false,
        })
    }

    pub fn id(&self) -> &str {
        &self.id
    }

    pub fn params(&self) -> &AgentParams {
        &self.params
    }

    /// Replace the `V_m` upper guard (e.g. with the station's `V̄_m`), validated.
    pub fn set_v_m_max(&mut self, v_m_max: f64) -> Result<(), StepError> {
        let mut p = self.params.clone();
        p.v_m_max = v_m_max;
        p.validate()?;
        self.params = p;
        Ok(())
    }

    /// Replace the arrival-time model (e.g. with the online estimator's best fit), validated
    /// against `V_lb` and the `V_m` guard; an invalid model leaves the old one.
    pub fn set_battery(&mut self, battery: ExponentialBattery) -> Result<(), StepError> {
        if battery == self.params.battery {
            return Ok(());
        }
        let mut p = self.params.clone();
        p.battery = battery;
        p.validate()?;
        self.params = p;
        Ok(())
    }

    /// Use `reserve` for the energy row and the short-of-energy test (`None`: the arrival-time
    /// model), validated against `V_lb`; an invalid model leaves the old one.
    pub fn set_reserve(&mut self, reserve: Option<Reserve>) -> Result<(), StepError> {
        if let Some(r) = reserve {
            r.battery.check_lower_bound(self.params.v_lb)?;
            non_negative("reserve.voltage_margin", r.voltage_margin)?;
        }
        self.reserve = reserve;
        Ok(())
    }

    /// The fleet's shortest discharge time `T_A` from `V0` to its `V_m` floor
    /// `V_lb + v_lb_margin` ((5.19) with that floor; s; `None`: unknown). On entering
    /// the station `V_m` then jumps not to `V_lb` (Theorem 5) but to the `V_m` whose discharge
    /// from `V0` takes as long, `V0 − k_b + k_b e^{−k_e T_A}` (its floor for the neediest robot):
    /// every robot's cycle is then `T_ch + T_A`, the period (5.41) assumes, and Theorem 5's
    /// argument (separations carry over from one cycle to the next) holds for a heterogeneous
    /// fleet too. For a homogeneous fleet both jumps are the same.
    pub fn set_fleet_discharge(&mut self, t_a_full: Option<f64>) {
        self.fleet_discharge = t_a_full.filter(|t| t.is_finite() && *t > 0.0);
    }

    /// Keep `(1 + share) δ_t` in the pairwise barriers instead of `δ_t` (the thesis's 0), for
    /// arrival times that are predictions of a fitted model
    /// ([`crate::estimator::EstimatorSettings::spacing_guard`]). The reported `delta_t` stays
    /// the one agreed; a share outside `[0, 0.2]` is refused and leaves the old one.
    pub fn set_spacing_guard(&mut self, share: f64) -> Result<(), StepError> {
        finite("spacing_guard", share)?;
        if !(0.0..=crate::estimator::MAX_SPACING_GUARD).contains(&share) {
            return Err(StepError::OutOfRange {
                name: "spacing_guard",
                value: share,
                lo: 0.0,
                hi: crate::estimator::MAX_SPACING_GUARD,
            });
        }
        self.spacing_guard = share;
        Ok(())
    }

    /// V, the `V_m` a robot takes on entering the station.
    pub fn entry_v_m(&self) -> f64 {
        let p = &self.params;
        let floor = p.v_m_floor();
        self.fleet_discharge.map_or(floor, |t| {
            p.battery
                .discharge(p.battery.v0(), t)
                .clamp(floor, p.v_m_max.max(floor))
        })
    }

    /// What the energy row uses: the reserve, or the arrival-time model with no margin.
    pub fn reserve(&self) -> Reserve {
        self.reserve.unwrap_or(Reserve {
            battery: self.params.battery,
            voltage_margin: 0.0,
            measured: None,
        })
    }

    /// The QP of the last filtered step (objective and rows with their stage masks), for
    /// benchmarks and inspection; `None` before the first step outside the station.
    pub fn last_problem(&self) -> Option<(Objective, &[Row])> {
        self.objective.map(|o| (o, self.rows.as_slice()))
    }

    /// Own arrival time (5.20).
    pub fn arrival_time(&self, voltage: f64, v_m: f64) -> f64 {
        self.params.battery.arrival_time(voltage, v_m)
    }

    fn check_input(&self, input: &StepInput<'_>) -> Result<(), StepError> {
        let s = &input.state;
        finite("position.x", s.position.x)?;
        finite("position.y", s.position.y)?;
        positive("voltage", s.voltage)?;
        self.params.battery.check_voltage("voltage", s.voltage)?;
        let r = self.reserve();
        r.battery
            .check_voltage("voltage", s.voltage - r.voltage_margin)?;
        positive("v_m", s.v_m)?;
        self.params.battery.check_voltage("v_m", s.v_m)?;
        finite("u_nom.x", input.u_nom.x)?;
        finite("u_nom.y", input.u_nom.y)?;
        positive("dt", input.dt)?;
        if let Some(p) = input.peers.iter().find(|p| !p.t_a.is_finite()) {
            return Err(StepError::PeerNotFinite {
                peer: p.id.to_string(),
            });
        }
        Ok(())
    }

    /// One control step.
    pub fn step(&mut self, input: &StepInput<'_>) -> Result<StepOutput, StepError> {
        self.check_input(input)?;
        let p = &self.params;
        let s = input.state;
        let distance = p.station.distance(s.position);
        if distance <= p.station.radius {
            return Ok(self.inside_station(input, distance));
        }
        self.charged = false;
        let battery = p.battery;
        let reserve = self.reserve();
        let own_t_a = battery.arrival_time(s.voltage, s.v_m);
        let b = Barriers {
            energy: energy_barrier(
                &reserve.battery,
                &p.station,
                p.v_r,
                s.position,
                reserve.safe_voltage(s.voltage),
                s.v_m,
            )?,
            drain: p
                .drain_bound
                .map(|d| {
                    let v = reserve.drain_voltage(s.voltage);
                    d.barrier(&p.station, p.v_r, s.position, v, s.v_m)
                })
                .transpose()?,
            lower: lower_bound_barrier(s.v_m, p.v_m_floor(), p.gains.k_p),
            upper: upper_bound_barrier(s.v_m, p.v_m_max, p.gains.k_p),
        };
        // Short of energy: even the thesis's straight return at v_r would arrive below V_lb
        // by the model (5.6) itself (Γ(D) is the conservative bound of that drop, so the
        // robot is then outside the safe set too). Under (5.6) the discharge depends on time
        // only, so the fastest straight return brings it home with the most charge left.
        // Short of the conservative bound only, the QP's recovering barrier decides. The
        // same test under the drain bound, when one is set.
        let shortfall = p.v_lb - reserve.lowest_arrival(p, s.voltage, distance, p.v_r);
        let delta_t = input.delta_t.unwrap_or(p.delta_t) * (1.0 + self.spacing_guard);
        let assembly = self.assemble(input, own_t_a, delta_t, &b);
        let ret = self.fallback_point(s.position, &b.lower);
        let out = if shortfall > 0.0 {
            FilterOutcome {
                z: ret,
                resolution: Resolution::Fallback {
                    reason: FallbackReason::ShortOfEnergy,
                },
                last_solve: None,
                solves: 0,
                iterations: 0,
            }
        } else {
            self.solve(&assembly, ret)
        };
        Ok(self.finish(input, out, own_t_a, distance, &b, assembly))
    }

    /// The staged filter. Stage 1's rows are built only when stage 0 has no solution (the
    /// shared slack needs a search, and most steps never get there).
    fn solve(&mut self, a: &Assembly, ret: [f64; 3]) -> FilterOutcome {
        let objective = self.objective.expect("assemble sets the objective");
        let first = self.filter.filter_stages(&objective, &self.rows, 0..1, ret);
        if !matches!(first.resolution, Resolution::Fallback { .. }) {
            return first;
        }
        // Without pairs there is nothing to balance: straight to dropping coordination.
        let from = if self.push_balanced_rows(a.eta_range) {
            1
        } else {
            2
        };
        let mut out = self
            .filter
            .filter_stages(&objective, &self.rows, from..STAGES, ret);
        out.solves += first.solves;
        out.iterations += first.iterations;
        out.last_solve = out.last_solve.or(first.last_solve);
        out
    }

    /// The straight return at the fastest admissible speed (Theorem 4 holds at any speed
    /// `≥ v_r`; under (5.6) the discharge depends on time only, so faster keeps more charge),
    /// with `V_m` lowered as fast as its floor row allows.
    fn fallback_point(&self, x: Vec2, lower: &Barrier) -> [f64; 3] {
        let p = &self.params;
        let ret = p.station.straight_return(x, p.fallback_speed());
        // The floor row at equality: k_p η / V_m = −β_L h_L.
        let eta_floor = lower.rhs(p.gains.beta_l) / lower.gain[2];
        [ret.x, ret.y, eta_floor.min(0.0)]
    }

    /// Builds the objective and the rows of the QP (5.33) in `self.rows`.
    /// The pairwise barriers `h_cij` (5.23) with the peers that count for spacing, into
    /// `self.pairs`; the nearest (lowest `h`) with its id, and how many peers counted.
    fn pair_barriers(
        &mut self,
        input: &StepInput<'_>,
        own_t_a: f64,
        delta_t: f64,
    ) -> (Option<(f64, String)>, usize) {
        let p = &self.params;
        self.pairs.clear();
        let mut nearest: Option<(f64, String)> = None;
        let mut considered = 0;
        for peer in input
            .peers
            .iter()
            .filter(|q| counts_for_spacing(q, delta_t))
        {
            considered += 1;
            let b = pair_barrier(
                &p.battery,
                input.state.v_m,
                own_t_a,
                peer.t_a,
                delta_t,
                p.tie_floor,
                TieBreak::from_ids(&self.id, peer.id),
            );
            if nearest.as_ref().is_none_or(|(h, _)| b.h < *h) {
                nearest = Some((b.h, peer.id.to_owned()));
            }
            self.pairs.push(b);
        }
        (nearest, considered)
    }

    fn assemble(
        &mut self,
        input: &StepInput<'_>,
        own_t_a: f64,
        delta_t: f64,
        b: &Barriers,
    ) -> Assembly {
        let (energy, lower, upper) = (&b.energy, &b.lower, &b.upper);
        let g = self.params.gains;
        let v_m = input.state.v_m;
        // Members of the composition (5.32): pairwise barriers with N'_i, then h_L and h_U.
        let (nearest, considered) = self.pair_barriers(input, own_t_a, delta_t);
        let p = &self.params;
        let members = || {
            let pairs = self.pairs.iter().map(|b| (b, RowClass::Coordination));
            pairs.chain([(lower, RowClass::VmLower), (upper, RowClass::VmUpper)])
        };
        let comp = compose(members().map(|(b, _)| b.h)).expect("the bounds are always members");

        // The ε set uses the common rhs −β_c h_ci (5.33) in stage 0 only.
        self.rows.clear();
        self.rows.push(Row {
            a: energy.gain,
            rhs: energy.rhs(g.beta_s),
            class: RowClass::Energy,
            stages: EVERY_STAGE,
        });
        // The drain bound is energy too: in every stage.
        if let Some(d) = &b.drain {
            self.rows.push(Row {
                a: d.gain,
                rhs: d.rhs(g.beta_s),
                class: RowClass::DriveVoltage,
                stages: EVERY_STAGE,
            });
        }
        let mut a = Assembly {
            comp,
            eta_range: (f64::NEG_INFINITY, f64::INFINITY),
            nearest,
            considered,
            active_pairs: 0,
            active_lower: false,
            active_upper: false,
        };
        for (b, class) in members() {
            if comp.in_active_set(b.h, g.epsilon) {
                match class {
                    RowClass::Coordination => a.active_pairs += 1,
                    RowClass::VmLower => a.active_lower = true,
                    _ => a.active_upper = true,
                }
                self.rows.push(Row {
                    a: b.gain,
                    rhs: b.rhs_with(g.beta_c, comp.h),
                    class,
                    stages: 0b0001,
                });
            }
        }
        self.objective = Some(Objective {
            weights: [1.0, 1.0, g.w_eta],
            nominal: [input.u_nom.x, input.u_nom.y, 0.0],
            speed_limit: p.u_max.map(|max| SpeedLimit { max, axes: [0, 1] }),
        });
        a.eta_range = self.push_bound_rows(v_m, input.dt, lower, upper);
        a
    }

    /// The rows that keep `V_m` in its band whatever coordination asks; returns the range of
    /// `η` they allow.
    ///
    /// The floor is in every stage: whatever the pairwise rows ask, V_m never goes below
    /// V_lb + margin (the min-composition alone protects h_L only while h_ci ≥ 0, which a
    /// peer can break). In stages 0–1 as its level over the step, V_m + η dt ≥ V_f — exact
    /// for the integrator (5.21), and binding only next to the floor, so coordination keeps
    /// the room the thesis gives it; once coordination is dropped as h_L's own row
    /// (5.29)–(5.30).
    fn push_bound_rows(
        &mut self,
        v_m: f64,
        dt: f64,
        lower: &Barrier,
        upper: &Barrier,
    ) -> (f64, f64) {
        let g = self.params.gains;
        let floor = Row {
            a: [0.0, 0.0, 1.0],
            rhs: (self.params.v_m_floor() - v_m) / dt,
            class: RowClass::VmLower,
            stages: 0b0011,
        };
        let guard = Row {
            a: upper.gain,
            rhs: upper.rhs(g.beta_l),
            class: RowClass::VmUpper,
            stages: 0b0110,
        };
        self.rows.push(floor);
        self.rows.push(Row {
            a: lower.gain,
            rhs: lower.rhs(g.beta_l),
            class: RowClass::VmLower,
            stages: 0b1100,
        });
        self.rows.push(guard);
        (floor.rhs, guard.rhs / guard.a[2])
    }

    /// Stage 1's rows: each pairwise condition (5.26) with its own `h`, relaxed by the least
    /// common slack that some `η ∈ [lo, hi]` (the floor and the upper guard) satisfies, plus a
    /// hair so the feasible set is not a single point. `false` (no rows) without pairs.
    fn push_balanced_rows(&mut self, (lo, hi): (f64, f64)) -> bool {
        let beta = self.params.gains.beta_c;
        let Some(slack) = shared_slack(&self.pairs, beta, lo, hi) else {
            return false;
        };
        let slack = slack + 1e-3 * slack + 1e-12;
        for b in &self.pairs {
            self.rows.push(Row {
                a: b.gain,
                rhs: b.rhs(beta) - slack,
                class: RowClass::Coordination,
                stages: BALANCED,
            });
        }
        true
    }

    /// The step's output from the filter's outcome.
    fn finish(
        &self,
        input: &StepInput<'_>,
        out: FilterOutcome,
        own_t_a: f64,
        distance: f64,
        b: &Barriers,
        a: Assembly,
    ) -> StepOutput {
        let (energy, lower, upper) = (&b.energy, &b.lower, &b.upper);
        let p = &self.params;
        let s = input.state;
        let relaxation = match out.resolution {
            Resolution::Relaxed { stage: 1 } => Relaxation::Balanced,
            Resolution::Relaxed { stage: 2 } => Relaxation::Coordination,
            Resolution::Relaxed { .. } => Relaxation::UpperGuard,
            _ => Relaxation::None,
        };
        let energy_binding = match out.resolution {
            Resolution::PassedThrough => false,
            Resolution::Fallback { .. } => true,
            _ => self
                .rows
                .iter()
                .filter(|r| matches!(r.class, RowClass::Energy | RowClass::DriveVoltage))
                .any(|r| r.slack(&out.z) <= 1e-7 * (1.0 + r.rhs.abs())),
        };
        let phase = if s.phase == Phase::Returning || energy_binding {
            Phase::Returning
        } else {
            Phase::Mission
        };
        let eta = out.z[2];
        // V̇_m = η (5.21); the clamp makes the floor exact in discrete time.
        let v_m_next = (s.v_m + eta * input.dt).max(p.v_m_floor());
        let command = Vec2::new(out.z[0], out.z[1]);
        StepOutput {
            command,
            v_m: v_m_next,
            eta,
            phase,
            t_a: own_t_a,
            diagnostics: Diagnostics {
                action: Action::Filtered,
                distance,
                h_s: Some(energy.h),
                h_drain: b.drain.map(|d| d.h),
                h_l: lower.h,
                h_u: upper.h,
                h_c: a.comp.h,
                h_c_pair_min: a.nearest.as_ref().map(|(h, _)| *h),
                nearest_peer: a.nearest.map(|(_, id)| id),
                peers_considered: a.considered,
                active_pairs: a.active_pairs,
                active_lower: a.active_lower,
                active_upper: a.active_upper,
                energy_binding,
                resolution: Some(out.resolution),
                relaxation,
                last_solve: out.last_solve,
                solves: out.solves,
                iterations: out.iterations,
                delta_t: input.delta_t.unwrap_or(p.delta_t),
                arrival_voltage: matches!(out.resolution, Resolution::Fallback { .. }).then(|| {
                    self.reserve()
                        .lowest_arrival(p, s.voltage, distance, p.fallback_speed())
                }),
            },
        }
    }

    /// Inside the charging region: `V_m` jumps to `V_lb` (plus the margin) on entry (Theorem 5);
    /// hold until charged, then let the mission's command take the robot out.
    fn inside_station(&mut self, input: &StepInput<'_>, distance: f64) -> StepOutput {
        let s = input.state;
        let v_m = if s.phase == Phase::Charging {
            s.v_m
        } else {
            self.entry_v_m()
        };
        self.charged |= s.voltage >= self.params.battery.v0() - self.params.charged_tolerance;
        let p = &self.params;
        let (command, action) = if self.charged {
            (input.u_nom, Action::Leave)
        } else {
            (Vec2::zeros(), Action::Hold)
        };
        let lower = lower_bound_barrier(v_m, p.v_m_floor(), p.gains.k_p);
        let upper = upper_bound_barrier(v_m, p.v_m_max, p.gains.k_p);
        StepOutput {
            command,
            v_m,
            eta: 0.0,
            phase: Phase::Charging,
            t_a: p.battery.arrival_time(s.voltage, v_m),
            diagnostics: Diagnostics {
                action,
                distance,
                h_s: None,
                h_drain: None,
                h_l: lower.h,
                h_u: upper.h,
                h_c: lower.h.min(upper.h),
                h_c_pair_min: None,
                nearest_peer: None,
                peers_considered: 0,
                active_pairs: 0,
                active_lower: false,
                active_upper: false,
                energy_binding: false,
                resolution: None,
                relaxation: Relaxation::None,
                last_solve: None,
                solves: 0,
                iterations: 0,
                delta_t: input.delta_t.unwrap_or(p.delta_t),
                arrival_voltage: None,
            },
        }
    }
}
