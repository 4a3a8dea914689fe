//! FW2 (thesis chapter 6): energy sufficiency along a path planner's path to the station.
//!
//! A reference point `x_r = p(s)` slides along the smoothed path; the energy barrier `h_e`
//! (6.15)/(6.56) moves it (through `η = ṡ`) as the energy budget runs down, and the tracking
//! barrier `h_d` (6.19) keeps the robot within `d` of it. While `s ≤ ε_a` the first waypoint
//! tracks the robot (6.37); once the reference moves the path freezes (6.38) and new plans
//! are only admitted through Algorithm 2 (otherwise Sequential Path Construction (6.43)).
//!
//! The QP (6.41)–(6.42), or (6.73) for a unicycle, runs in the core [`SafetyFilter`] over
//! `z = [η, u_x, u_y]` with the speed limit as a cone. Lemma 12 makes the rows jointly feasible
//! for the model; when the plant cannot follow (a unicycle turning) they may need more than
//! the speed limit, and the filter relaxes the cone instead (solve without it, scale the
//! command down: `Relaxed { stage: 1 }`). Dropping a row would let the reference walk
//! backwards. Only if that fails too does the fallback keep the reference at the energy
//! row's pace and close the gap, `ė = −γ_d e`, at most at full speed.
//!
//! [`ReturnPolicy::Threshold`] is the thesis's baseline (6.76): the reference runs home at
//! `v_r` once the remaining energy share falls to `τ`.

use crate::cbf::ChargingStation;
use crate::filter::{
    FilterOutcome, FilterSettings, Objective, Resolution, Row, RowClass, SafetyFilter, SpeedLimit,
};
use crate::path::{
    sequential_path, HeadingReserve, HeadingTerms, PathError, ReserveScheme, SmoothPath, Smoothing,
    TurnProfile, TurningReserve,
};
use crate::power::{PowerError, PowerModel, ReturnStability, UnicyclePower};
use crate::Vec2;
use serde::{Deserialize, Serialize};

mod params;

pub use params::*;

/// What Algorithm 2 did with a planner's path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Admission {
    /// The candidate replaced the path.
    Admitted,
    /// The candidate would break (6.47a) or (6.47b): the old path was extended by SPC.
    Sequential { h_e: f64 },
    /// The path is frozen (`ζ(s) = 1`): the candidate was ignored.
    Frozen,
    /// The path was frozen, but the candidate leaves `h_e` well above the margin at `s = 0`:
    /// it replaced the path and the reference went back to the robot.
    Readmitted { h_e: f64 },
    /// The candidate is not a path (too few waypoints, zero length, not finite).
    Invalid { reason: String },
}

/// One control step's input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HomingInput {
    /// m, the controlled point (the handle point for a unicycle).
    pub position: Vec2,
    /// J, energy consumed since the last charge, `E`.
    pub energy: f64,
    /// W, the power drawn now (measured, or the model at the last command).
    pub power: f64,
    /// m/s, the mission's nominal command.
    pub nominal: Vec2,
    /// rad, the unicycle's heading, if measured. Without it the heading reserve prices the
    /// worst turn-around, `π`.
    pub heading: Option<f64>,
}

/// One control step's result.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HomingStep {
    /// m/s, the safe command.
    pub u: [f64; 2],
    /// 1/s, `η = ṡ`.
    pub eta: f64,
    /// The path parameter after the step.
    pub s: f64,
    /// m, the reference point `x_r = p(s)` before the step.
    pub reference: [f64; 2],
    /// J, `h_e` (6.15)/(6.56).
    pub h_e: f64,
    /// `h_b = s`.
    pub h_b: f64,
    /// m², `h_d` (6.19).
    pub h_d: f64,
    /// m, the path length `L`.
    pub length: f64,
    /// m, `L (1 − s)`.
    pub remaining: f64,
    /// m/s, `L̇` (6.32).
    pub l_dot: f64,
    /// W, the turning power reserved at `s` (0 for a single integrator).
    pub reserve: f64,
    /// J, the turning part of the price: what is reserved for the turns still to do.
    #[serde(default)]
    pub turning: f64,
    /// `ζ(s)`: the path is frozen.
    pub frozen: bool,
    /// The reference is heading home (ES-CBF: `η > 0`; baseline: past `τ`).
    pub returning: bool,
    pub resolution: Resolution,
}

/// Running totals, for status feeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct HomingCounters {
    pub steps: u64,
    pub admitted: u64,
    pub sequential: u64,
    pub frozen_refusals: u64,
    pub invalid_paths: u64,
    pub relaxations: u64,
    pub fallbacks: u64,
    /// Frozen paths replaced by a plan that passed admission at `s = 0`.
    #[serde(default)]
    pub readmitted: u64,
}

/// The FW2 controller of one robot.
#[derive(Debug, Clone)]
pub struct Homing {
    params: HomingParams,
    stability: ReturnStability,
    filter: SafetyFilter,
    path: Option<Track>,
    /// Buffers for the finite differences of `path_drift`.
    scratch: Option<Track>,
    s: f64,
    /// Baseline: `η = v_r / L` once returning.
    baseline_eta: Option<f64>,
    /// `η` of the last step.
    last_eta: f64,
    /// rad, the heading of the last step.
    heading: Option<f64>,
    counters: HomingCounters,
    rows: Vec<Row>,
    objective: Option<Objective>,
}

/// The terms of FW2's energy row (6.36)/(6.57) at one step.
#[derive(Debug, Clone, Copy)]
struct EnergyTerms {
    /// J, the price of the rest of the return per unit of `s`: `c L + δ̃`.
    price: f64,
    /// J, `h_e`.
    h_e: f64,
    /// W, the power drawn now.
    power: f64,
    /// W, the reserve's own drift `c L̇ (1 − s)` (see `path_drift`).
    dprice_dt: f64,
    /// W·s/m, the heading reserve's dependence on the command, `−c_ψ ∂Θ/∂θ n(θ)/ℓ`.
    per_command: Vec2,
}

/// The active path: raw waypoints (the first one tracks the robot) and their smoothing.
#[derive(Debug, Clone)]
struct Track {
    raw: Vec<Vec2>,
    smooth: SmoothPath,
    turn: TurnProfile,
    heading: HeadingReserve,
}

impl Track {
    fn new(raw: Vec<Vec2>, params: &HomingParams) -> Result<Self, PathError> {
        let smooth = SmoothPath::new(&raw, params.settings.smoothing)?;
        let mut track = Self {
            raw,
            smooth,
            turn: TurnProfile::default(),
            heading: HeadingReserve::default(),
        };
        track.reprice(params);
        Ok(track)
    }

    fn refresh(&mut self, params: &HomingParams) -> Result<(), PathError> {
        self.smooth.rebuild(&self.raw)?;
        self.reprice(params);
        Ok(())
    }

    /// The turning reserve of the smoothed path, by the configured scheme.
    fn reprice(&mut self, params: &HomingParams) {
        let RobotModel::Unicycle { power, reserve } = &params.settings.robot else {
            return;
        };
        let p = &params.settings;
        let trail = p.tracking + p.lag_slack;
        match reserve.scheme {
            ReserveScheme::Thesis => {
                self.turn
                    .rebuild(&self.smooth, power, reserve, p.v_r, p.tracking, trail)
            }
            ReserveScheme::Heading => {
                let c = HeadingReserve::per_radian(power, p.v_r, reserve.handle);
                let weave = reserve.weave / p.v_r;
                self.heading
                    .rebuild(&self.smooth, c, reserve.handle, trail, weave);
            }
        }
    }

    /// The turning reserve at `s` for a robot heading `heading`: (J, J per unit `s`, W at
    /// pace `v_r`, the command coefficient).
    fn turning(&self, params: &HomingParams, s: f64, heading: Option<f64>) -> Turning {
        let RobotModel::Unicycle { reserve, .. } = &params.settings.robot else {
            return Turning::default();
        };
        match reserve.scheme {
            ReserveScheme::Thesis => Turning {
                reserve: self.turn.integral(s),
                release: self.turn.value(s),
                power: self.turn.power(s),
                per_command: Vec2::zeros(),
            },
            ReserveScheme::Heading => {
                let HeadingTerms {
                    reserve: r,
                    release,
                    per_heading,
                } = self.heading.terms(s, heading);
                // ω = n(θ)·u/ℓ under the handle map (6.49).
                let per_command = heading.map_or(Vec2::zeros(), |h| {
                    Vec2::new(-h.sin(), h.cos()) * (-per_heading / reserve.handle)
                });
                Turning {
                    reserve: r,
                    release,
                    power: release * params.settings.v_r / self.smooth.length(),
                    per_command,
                }
            }
        }
    }
}

/// The turning part of the price at one point.
#[derive(Debug, Clone, Copy, Default)]
struct Turning {
    /// J, what is reserved for the turns still to do.
    reserve: f64,
    /// J per unit `s`, `−∂reserve/∂s`.
    release: f64,
    /// W, the turning power this reserve stands for at pace `v_r`.
    power: f64,
    /// W·s/m, `−∂reserve/∂θ ∂ω/∂u`.
    per_command: Vec2,
}

impl Homing {
    /// A controller for a robot at `position`; its first path is the straight line home,
    /// until a planner offers one.
    pub fn new(params: HomingParams, position: Vec2) -> Result<Self, HomingError> {
        let stability = params.validate()?;
        let mut homing = Self {
            params,
            stability,
            filter: SafetyFilter::new(FilterSettings::default()),
            path: None,
            scratch: None,
            s: 0.0,
            baseline_eta: None,
            last_eta: 0.0,
            heading: None,
            counters: HomingCounters::default(),
            rows: Vec::with_capacity(4),
            objective: None,
        };
        homing.straight_path(position);
        Ok(homing)
    }

    pub fn params(&self) -> &HomingParams {
        &self.params
    }

    pub fn policy(&self) -> ReturnPolicy {
        self.params.settings.policy
    }

    /// Lemma 12's figures for this configuration.
    pub fn stability(&self) -> ReturnStability {
        self.stability
    }

    pub fn counters(&self) -> HomingCounters {
        self.counters
    }

    /// The QP of the last step (objective and rows), for diagnostics and benchmarks.
    pub fn last_problem(&self) -> Option<(Objective, &[Row])> {
        self.objective.map(|o| (o, self.rows.as_slice()))
    }

    /// The path parameter `s`.
    pub fn s(&self) -> f64 {
        self.s
    }

    /// The smoothed path, if any.
    pub fn path(&self) -> Option<&SmoothPath> {
        self.path.as_ref().map(|t| &t.smooth)
    }

    /// `ζ(s)` (6.38): the path no longer follows the robot.
    pub fn frozen(&self) -> bool {
        match self.params.settings.policy {
            ReturnPolicy::Threshold { .. } => self.baseline_eta.is_some(),
            ReturnPolicy::EsCbf => self
                .path
                .as_ref()
                .is_some_and(|t| self.s * t.smooth.length() > self.params.settings.freeze_distance),
        }
    }

    /// Inside the charging region.
    pub fn arrived(&self, position: Vec2) -> bool {
        self.params.station.contains(position)
    }

    /// After a charge: the reference starts over at the robot, on the straight line home.
    pub fn reset(&mut self, position: Vec2) {
        self.s = 0.0;
        self.last_eta = 0.0;
        self.baseline_eta = None;
        self.straight_path(position);
    }

    fn straight_path(&mut self, position: Vec2) {
        let raw = vec![position, self.params.station.center];
        self.path = Track::new(raw, &self.params).ok();
    }

    /// `h_e` (6.15)/(6.56) of `track` at `s` with energy `energy` consumed, for a robot
    /// heading `heading`. The rows enforce `h_e − energy_margin ≥ 0`.
    fn energy_barrier(&self, track: &Track, s: f64, energy: f64, heading: Option<f64>) -> f64 {
        self.params.settings.e_nom - energy - price(&self.params, track, s, heading)
    }

    /// Algorithm 2: admit `candidate` (robot first, station last) if the path is not frozen
    /// and the candidate keeps (6.47a) `h_e ≥ 0` and (6.47b) the energy row at the nominal
    /// `(η, u) = (0, u_nom)`; otherwise extend the current path by SPC. The candidate's first
    /// waypoint is replaced by the robot's position. `nominal_power` is `P(u_nom)`, W.
    pub fn offer(
        &mut self,
        candidate: &[Vec2],
        position: Vec2,
        energy: f64,
        nominal_power: f64,
    ) -> Admission {
        let readmit = match (self.frozen(), self.readmit_above()) {
            (false, _) => None,
            (true, Some(above)) => Some(above),
            (true, None) => {
                self.counters.frozen_refusals += 1;
                return Admission::Frozen;
            }
        };
        let mut raw = Vec::with_capacity(candidate.len());
        raw.push(position);
        raw.extend_from_slice(candidate.get(1..).unwrap_or(&[]));
        let track = match Track::new(raw, &self.params) {
            Ok(t) => t,
            Err(e) => {
                self.counters.invalid_paths += 1;
                return Admission::Invalid {
                    reason: e.to_string(),
                };
            }
        };
        if self.params.settings.policy == ReturnPolicy::EsCbf {
            // A frozen path is only replaced from `s = 0`, the reference back at the robot.
            let s = if readmit.is_some() { 0.0 } else { self.s };
            let h_e = self.energy_barrier(&track, s, energy, self.heading);
            // (6.47b) with η_nom = 0 and L̇ = 0 (w_1 is at the robot).
            let h = h_e - self.params.settings.energy_margin;
            let ok = h >= 0.0 && -nominal_power >= -self.params.settings.gains.gamma_e * h;
            if let Some(above) = readmit {
                if !(ok && h >= above) {
                    self.counters.frozen_refusals += 1;
                    return Admission::Frozen;
                }
                self.counters.readmitted += 1;
                self.s = 0.0;
                self.last_eta = 0.0;
                self.path = Some(track);
                return Admission::Readmitted { h_e };
            }
            if !ok && self.path.is_some() {
                self.counters.sequential += 1;
                let kappa = self.params.settings.kappa;
                if let Some(current) = self.path.as_mut() {
                    if current.raw.len() < crate::wire::MAX_PATH_WAYPOINTS {
                        current.raw = sequential_path(&current.raw, kappa);
                        // The inserted point is collinear: the smoothing cannot fail.
                        let _ = current.refresh(&self.params);
                    }
                }
                return Admission::Sequential { h_e };
            }
        }
        self.counters.admitted += 1;
        self.path = Some(track);
        Admission::Admitted
    }

    /// J: ES-CBF re-admits a plan over a frozen path when it leaves `h_e` this far above the
    /// margin at `s = 0`; the baseline never does.
    fn readmit_above(&self) -> Option<f64> {
        match self.params.settings.policy {
            ReturnPolicy::EsCbf => self
                .params
                .settings
                .readmit
                .then_some(self.params.settings.readmit_above),
            ReturnPolicy::Threshold { .. } => None,
        }
    }

    /// One control step of `dt` seconds: solve the QP at the current state, then advance `s`
    /// and the first waypoint.
    pub fn step(&mut self, input: &HomingInput, dt: f64) -> HomingStep {
        self.counters.steps += 1;
        let x = input.position;
        if self.path.is_none() {
            self.straight_path(x);
        }
        let p = self.params;
        self.heading = input.heading.filter(|h| h.is_finite());
        let heading = self.heading;
        let Some(track) = self.path.as_ref() else {
            // At the station centre: nothing to guard.
            return self.pass_through(input);
        };
        let linear = p.settings.robot.linear();
        let c = linear.per_metre(p.settings.v_r);
        let l = track.smooth.length();
        let s = self.s;

        self.baseline_eta = baseline_trigger(&p.settings, self.baseline_eta, input.energy, l);
        let frozen = self.frozen();
        let x_r = track.smooth.point(s);
        let tangent = track.smooth.tangent(s);
        let e = x - x_r;

        let w1 = track.raw[0];
        let (xi, l_dot) = first_waypoint_motion(track, x, frozen, p.settings.track_gain);
        let scratch = self.scratch.get_or_insert_with(|| track.clone());
        let (dxr_dt, dprice_dt) = path_drift(&p, track, scratch, xi, s, heading);

        let turning = track.turning(&p, s, heading);
        let h_e = self.energy_barrier(track, s, input.energy, heading);
        let h_b = s;
        let h_d = 0.5 * (p.settings.tracking * p.settings.tracking - e.norm_squared());

        // Rows over z = [η, u_x, u_y].
        self.rows.clear();
        let tracking_row = Row {
            a: [e.dot(&tangent), -e.x, -e.y],
            rhs: -p.settings.gains.gamma_d * h_d - e.dot(&dxr_dt),
            class: RowClass::PathTracking,
            stages: 0,
        };
        let energy = EnergyTerms {
            price: c * l + turning.release,
            h_e,
            power: input.power,
            dprice_dt,
            per_command: turning.per_command,
        };
        let (nominal_eta, stages, fallback_eta) = self.push_policy_rows(tracking_row, energy, h_b);
        // On the way home the mission's pull no longer matters, and its sideways part costs a
        // unicycle turning power the return is not priced for: follow the reference instead.
        let nominal_u = self.return_nominal(input, frozen, x_r, tangent, dxr_dt);
        let chase = chase_reference(&p, tangent * fallback_eta + dxr_dt, e);
        let fallback = [fallback_eta, chase.x, chase.y];
        let out = self.solve([nominal_eta, nominal_u.x, nominal_u.y], stages, fallback);
        let eta = out.z[0];
        let u = Vec2::new(out.z[1], out.z[2]);
        self.last_eta = eta;
        self.advance(eta, dt, x, (!frozen).then_some(w1));
        HomingStep {
            u: [u.x, u.y],
            eta,
            s: self.s,
            reference: [x_r.x, x_r.y],
            h_e,
            h_b,
            h_d,
            length: l,
            remaining: l * (1.0 - s),
            l_dot,
            reserve: turning.power,
            turning: turning.reserve,
            frozen,
            returning: self.returning(eta, s, frozen),
            resolution: out.resolution,
        }
    }

    /// Advance `s` by `η dt` (6.14) and, unless the path is frozen, the first waypoint `w1`
    /// toward the robot at `x` (6.37), integrated exactly for this step.
    fn advance(&mut self, eta: f64, dt: f64, x: Vec2, w1: Option<Vec2>) {
        self.s = (self.s + eta * dt).clamp(0.0, 1.0);
        let (Some(w1), Some(track)) = (w1, self.path.as_mut()) else {
            return;
        };
        track.raw[0] = x + (w1 - x) * (-self.params.settings.track_gain * dt).exp();
        if track.refresh(&self.params).is_err() {
            // w_1 reached the station: keep the last good smoothing.
            track.raw[0] = w1;
        }
    }

    /// The rows of the return policy (and the tracking row) into `self.rows`: ES-CBF's energy
    /// and progress rows, or the baseline's fixed pace. Returns the nominal `η`, the stages to
    /// solve and the fallback's `η`.
    fn push_policy_rows(
        &mut self,
        tracking_row: Row,
        energy: EnergyTerms,
        h_b: f64,
    ) -> (f64, u8, f64) {
        let p = self.params;
        match (self.params.settings.policy, self.baseline_eta) {
            (ReturnPolicy::EsCbf, _) => {
                // (6.36)/(6.57): (cL + δ̃) η ≥ −γ_e h_e + P + c L̇ (1 − s), the last term
                // measured with the reserve's own drift (see `path_drift`).
                let energy_row = Row {
                    a: [energy.price, 0.0, 0.0],
                    rhs: -p.settings.gains.gamma_e * (energy.h_e - p.settings.energy_margin)
                        + energy.power
                        + energy.dprice_dt,
                    class: RowClass::PathEnergy,
                    stages: 0b1,
                };
                self.rows.push(energy_row);
                if energy.per_command != Vec2::zeros() {
                    // The heading reserve: turning the robot away from the path costs reserve
                    // through the command, turning it toward the path earns nothing here.
                    // `max(0, −∂Θ/∂θ ω(u))` is convex, so it is the two rows together.
                    // Credit for turning let the QP weave to satisfy the row.
                    self.rows.push(Row {
                        a: [energy.price, energy.per_command.x, energy.per_command.y],
                        ..energy_row
                    });
                }
                self.rows.push(Row {
                    a: [1.0, 0.0, 0.0],
                    rhs: -p.settings.gains.gamma_b * h_b,
                    class: RowClass::PathProgress,
                    stages: 0b1,
                });
                self.rows.push(Row {
                    stages: 0b1,
                    ..tracking_row
                });
                // Fallback: the reference keeps the pace the energy row demands (never
                // backwards), and the robot chases it at full speed.
                let energy_row = self.rows[0];
                let pace = (energy_row.rhs / energy_row.a[0]).max(-p.settings.gains.gamma_b * h_b);
                (0.0, 1, pace)
            }
            (ReturnPolicy::Threshold { .. }, eta_b) => {
                let eta = eta_b.unwrap_or(0.0);
                for sign in [1.0, -1.0] {
                    self.rows.push(Row {
                        a: [sign, 0.0, 0.0],
                        rhs: sign * eta,
                        class: RowClass::PathProgress,
                        stages: 0b1,
                    });
                }
                self.rows.push(Row {
                    stages: 0b1,
                    ..tracking_row
                });
                (eta, 1, eta)
            }
        }
    }

    /// The nominal velocity: the mission's, or once the path is frozen on the way home (with
    /// `return_nominal = "reference"`) the velocity that trails the reference by `d`.
    fn return_nominal(
        &self,
        input: &HomingInput,
        frozen: bool,
        x_r: Vec2,
        tangent: Vec2,
        dxr_dt: Vec2,
    ) -> Vec2 {
        let p = self.params;
        match (p.settings.return_nominal, frozen) {
            (ReturnNominal::Reference, true) => {
                // Trail the reference by `d` along the path, the regime Proposition 2 prices
                // (`δ_m = δ − d`): closing the gap instead would arrive early and waste
                // `(P(v_r)/v_r)·d` joules per return.
                let along = if tangent.norm() > 0.0 {
                    tangent.normalize()
                } else {
                    Vec2::zeros()
                };
                let trail = x_r - p.settings.tracking * along;
                let follow = tangent * self.last_eta + dxr_dt
                    - p.settings.gains.gamma_d * (input.position - trail);
                if follow.norm() > p.u_max {
                    follow * (p.u_max / follow.norm())
                } else {
                    follow
                }
            }
            _ => input.nominal,
        }
    }

    /// The QP over `z = [η, u]` toward `nominal` within the speed limit, counting what it
    /// had to give up.
    fn solve(&mut self, nominal: [f64; 3], stages: u8, fallback: [f64; 3]) -> FilterOutcome {
        let objective = Objective {
            weights: [1.0, 1.0, 1.0],
            nominal,
            speed_limit: Some(SpeedLimit {
                max: self.params.u_max,
                axes: [1, 2],
            }),
        };
        self.objective = Some(objective);
        let out = self.solve_within_speed(&objective, stages, fallback);
        match out.resolution {
            Resolution::Relaxed { .. } => self.counters.relaxations += 1,
            Resolution::Fallback { .. } => self.counters.fallbacks += 1,
            _ => {}
        }
        out
    }

    /// Whether the robot counts as going home: for ES-CBF once the reference moves (or the
    /// path froze), for the baseline once its threshold tripped.
    fn returning(&self, eta: f64, s: f64, frozen: bool) -> bool {
        match self.params.settings.policy {
            ReturnPolicy::EsCbf => eta > 0.0 && s > 0.0 || frozen,
            ReturnPolicy::Threshold { .. } => self.baseline_eta.is_some(),
        }
    }

    /// Solve the QP; when the rows need more speed than the limit, solve them without the cone
    /// and scale the command down. Its direction then changes smoothly from one step to the
    /// next, where switching to a separate fallback law made a unicycle weave (and pay turning
    /// power for it).
    fn solve_within_speed(
        &mut self,
        objective: &Objective,
        stages: u8,
        fallback: [f64; 3],
    ) -> FilterOutcome {
        let u_max = self.params.u_max;
        let mut out: FilterOutcome = self.filter.filter(objective, &self.rows, stages, fallback);
        if let Resolution::Fallback { .. } = out.resolution {
            // The rows need more speed than the limit: solve them without the cone and scale
            // the command down. Its direction then changes smoothly from one step to the
            // next, where switching to a separate fallback law made a unicycle weave (and
            // pay turning power for it).
            let free = Objective {
                speed_limit: None,
                ..*objective
            };
            let relaxed = self.filter.filter(&free, &self.rows, stages, fallback);
            if matches!(
                relaxed.resolution,
                Resolution::PassedThrough | Resolution::Modified
            ) {
                let mut z = relaxed.z;
                let speed = z[1].hypot(z[2]);
                if speed > u_max {
                    z[1] *= u_max / speed;
                    z[2] *= u_max / speed;
                }
                out = FilterOutcome {
                    z,
                    resolution: Resolution::Relaxed { stage: 1 },
                    solves: out.solves + relaxed.solves,
                    iterations: out.iterations + relaxed.iterations,
                    last_solve: relaxed.last_solve,
                };
            }
        }
        out
    }

    fn pass_through(&self, input: &HomingInput) -> HomingStep {
        HomingStep {
            u: [input.nominal.x, input.nominal.y],
            eta: 0.0,
            s: self.s,
            reference: [input.position.x, input.position.y],
            h_e: self.params.settings.e_nom - input.energy,
            h_b: self.s,
            h_d: 0.5 * self.params.settings.tracking * self.params.settings.tracking,
            length: 0.0,
            remaining: 0.0,
            l_dot: 0.0,
            reserve: 0.0,
            turning: 0.0,
            frozen: false,
            returning: false,
            resolution: Resolution::PassedThrough,
        }
    }
}

/// J, what the barrier reserves for the way home from `p(s)`:
/// `(P(v_r)/v_r)(L(1 − s) − δ_m) + ∫_s^1 δ̃` (6.15)/(6.56).
fn price(params: &HomingParams, track: &Track, s: f64, heading: Option<f64>) -> f64 {
    let c = params
        .settings
        .robot
        .linear()
        .per_metre(params.settings.v_r);
    c * (track.smooth.remaining(s) - params.delta_m()) + track.turning(params, s, heading).reserve
}

/// The effect of `w_1` moving with velocity `ξ` on the reference point and on the price, at
/// fixed `s`: `(∂x_r/∂t, ∂price/∂t)` by central differences on the exact smoothing.
///
/// `∂x_r/∂t` is (6.34)–(6.35); (6.35) keeps only the knot terms, this also has the direct
/// term of `w̄_1`, which is most of it at `s = 0` where `x_r = w_1`. `∂price/∂t` is the
/// `(P(v_r)/v_r) L̇ (1 − s)` of (6.36) plus what (6.36) leaves out: the turning reserve's own
/// dependence on `L` and on the knots (its `Δ_ε` floor alone costs `Δ_ε/v_r` per metre).
fn path_drift(
    params: &HomingParams,
    track: &Track,
    scratch: &mut Track,
    xi: Vec2,
    s: f64,
    heading: Option<f64>,
) -> (Vec2, f64) {
    let speed = xi.norm();
    if speed == 0.0 {
        return (Vec2::zeros(), 0.0);
    }
    let h = 1e-6 * (1.0 + track.smooth.length()) / speed;
    let mut probe = |offset: f64| -> Option<(Vec2, f64)> {
        scratch.raw.clear();
        scratch.raw.extend_from_slice(&track.raw);
        scratch.raw[0] += offset * xi;
        scratch.refresh(params).ok()?;
        Some((scratch.smooth.point(s), price(params, scratch, s, heading)))
    };
    match (probe(h), probe(-h)) {
        (Some((xa, pa)), Some((xb, pb))) => ((xa - xb) / (2.0 * h), (pa - pb) / (2.0 * h)),
        _ => (Vec2::zeros(), 0.0),
    }
}

/// First-waypoint tracking (6.37): the velocity `ξ` of `w_1` toward the robot at `x` (none
/// once frozen) and its effect on the length, `L̇` (6.32).
fn first_waypoint_motion(track: &Track, x: Vec2, frozen: bool, gain: f64) -> (Vec2, f64) {
    let xi = if frozen {
        Vec2::zeros()
    } else {
        -gain * (track.raw[0] - x)
    };
    let first = track.smooth.waypoints()[1] - track.smooth.waypoints()[0];
    let l_dot = if first.norm() > 0.0 {
        -first.normalize().dot(&xi)
    } else {
        0.0
    };
    (xi, l_dot)
}

/// The baseline's pace `η = v_r / l` (6.76): set once `(E_nom − E)/E_nom ≤ τ` for a path of
/// length `l`, then kept; ES-CBF has none.
fn baseline_trigger(p: &HomingSettings, pace: Option<f64>, energy: f64, l: f64) -> Option<f64> {
    match p.policy {
        ReturnPolicy::Threshold { tau }
            if pace.is_none() && (p.e_nom - energy) / p.e_nom <= tau =>
        {
            Some(p.v_r / l)
        }
        _ => pace,
    }
}

/// The fallback command: move with the reference (`reference_velocity`) and close the gap
/// `e = x − x_r`, `ė = −γ_d e`, which satisfies the tracking row whenever the speed limit
/// allows it; clipped to `u_max`.
fn chase_reference(p: &HomingParams, reference_velocity: Vec2, e: Vec2) -> Vec2 {
    let follow = reference_velocity - p.settings.gains.gamma_d * e;
    if follow.norm() > p.u_max {
        follow * (p.u_max / follow.norm())
    } else {
        follow
    }
}
