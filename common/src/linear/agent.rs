//! One robot's chapter-4 step: Algorithm 1 picks `η`, then the motion rows of (4.53) pick `u`.
//!
//! The QP (4.53) is block-diagonal (the motion rows have no `η`, the coordination row no
//! `u`), so it splits into two passes: `η` in closed form (one dimension), then `u` through
//! the shared filter. Solving `η` first lets the energy
//! row use the full derivative (4.50) with the chosen `η`: the `u'` of (4.52), so that a
//! rising `E_min` cannot break `h_s ≥ 0` behind the motion row's back.

use super::{
    algorithm_1, conflict_margin, counts, energy_barrier, follow_rate, overcharge_barrier,
    pass_behind, remark_2, switching_gain, Choice, Coordination, LinearError, LinearParams, Yield,
};
use crate::agent::PeerView;
use crate::capacity::linear_e_m_bar;
use crate::check::positive;
use crate::filter::{
    FilterSettings, Objective, Resolution, Row, RowClass, SafetyFilter, SpeedLimit,
};
use crate::Vec2;

/// One step's inputs.
#[derive(Debug, Clone, Copy)]
pub struct LinearInput<'a> {
    /// m, the controlled point.
    pub position: Vec2,
    /// V, the battery `E`.
    pub energy: f64,
    /// V, the current `E_min`.
    pub e_min: f64,
    /// Peers with their `T_L` (4.12) aged to now in `t_a`; a charging peer's is
    /// `t_arrived − now`.
    pub peers: &'a [PeerView<'a>],
    /// m/s, the mission's nominal velocity.
    pub u_nom: Vec2,
    /// s, until the next step (integrates `Ė_min = η` (4.23)).
    pub dt: f64,
}

/// One step's answer and what led to it.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearOutput {
    /// m/s, the safe velocity.
    pub u: Vec2,
    /// V/s, `η` (4.23).
    pub eta: f64,
    /// V, `E_min + η dt`, the next step's `E_min`.
    pub e_min: f64,
    /// s, own arrival time (4.12) at the start of the step.
    pub t_l: f64,
    pub inside: bool,
    pub h_s: f64,
    pub h_ov: f64,
    /// `β` of (4.13) used this step.
    pub beta: f64,
    /// The left-hand side of (4.22).
    pub margin: f64,
    pub yielded: Yield,
    pub choice: Choice,
    /// How the motion pass and the `η` pass ended.
    pub motion: Resolution,
    pub schedule: Resolution,
}

/// A robot's chapter-4 layer: its parameters, identity and the shared filter.
#[derive(Debug, Clone)]
pub struct LinearAgent {
    id: String,
    params: LinearParams,
    filter: SafetyFilter,
    rows: Vec<Row>,
    /// The peer this robot is passing behind, until it is `δ_t` behind it.
    passing: Option<String>,
    /// The last step's pair with a peer behind: its id and the gap `T_Lj − T_Li`.
    last_pair: Option<(String, f64)>,
}

/// s/s, a gap to the peer behind that opens slower than this is stalled: that peer is not
/// moving later (a peer that is, under (4.45), opens it by `|α| |ΔT|`, seconds per second).
const STALLED_RATE: f64 = 0.1;

impl LinearAgent {
    pub fn new(id: impl Into<String>, params: LinearParams) -> Result<Self, LinearError> {
        params.validate()?;
        Ok(Self {
            id: id.into(),
            params,
            filter: SafetyFilter::new(FilterSettings::default()),
            rows: Vec::with_capacity(4),
            passing: None,
            last_pair: None,
        })
    }

    pub fn id(&self) -> &str {
        &self.id
    }

    pub fn params(&self) -> &LinearParams {
        &self.params
    }

    /// One control step (sans-IO: the caller integrates the plant and `E_min`).
    pub fn step(&mut self, input: &LinearInput<'_>) -> Result<LinearOutput, LinearError> {
        let dt = positive("dt", input.dt)?;
        crate::check::finite("u_nom.x", input.u_nom.x)?;
        crate::check::finite("u_nom.y", input.u_nom.y)?;
        let p = self.params;
        let inside = p.station.contains(input.position);
        let t_l = p.battery.arrival_time(input.energy, input.e_min);
        let mut s = energy_barrier(&p, input.position, input.energy, input.e_min)?;
        let d = p.station.distance(input.position);
        let cap = if inside {
            None
        } else {
            s.drift -= step_curvature(&p, d, dt);
            follow_rate(&p, &s, d)
        };
        let (eta, choice, schedule) = self.schedule(input, t_l, inside, dt, cap);
        // The η gain folded into the drift: (4.50) at the η just chosen.
        s.drift -= eta;
        s.gain[2] = 0.0;
        let ov = overcharge_barrier(&p, input.position, input.energy)?;
        let beta = switching_gain(&p.gains, inside);
        let margin = conflict_margin(&p.gains, beta, &s, &ov);
        let yielded = remark_2(inside, margin);
        self.rows.clear();
        if yielded != Yield::Energy {
            self.rows.push(row(s.gain, s.rhs(beta), RowClass::Energy));
        }
        if yielded != Yield::Overcharge {
            let rhs = ov.rhs(p.gains.beta_ov);
            self.rows.push(row(ov.gain, rhs, RowClass::Overcharge));
        }
        let objective = Objective {
            weights: [1.0, 1.0, 1.0],
            nominal: [input.u_nom.x, input.u_nom.y, 0.0],
            speed_limit: p.u_max.map(|max| SpeedLimit { max, axes: [0, 1] }),
        };
        // Outside, the straight return at the fastest admissible speed; inside, straight out
        // (only h_ov is left there, and leaving is what it asks).
        let speed = p.u_max.unwrap_or_else(|| p.holding_speed(d));
        let home = p.station.straight_return(input.position, speed);
        let fallback = if inside { -home } else { home };
        let out = self
            .filter
            .filter(&objective, &self.rows, 1, [fallback.x, fallback.y, 0.0]);
        Ok(LinearOutput {
            u: Vec2::new(out.z[0], out.z[1]),
            eta,
            e_min: input.e_min + eta * dt,
            t_l,
            inside,
            h_s: s.h,
            h_ov: ov.h,
            beta,
            margin,
            yielded,
            choice,
            motion: out.resolution,
            schedule,
        })
    }

    /// `η` from the coordination row ([`Self::coordinate`]), the floor
    /// `E_min + η dt ≥ E_lb + k_e dt` and the ceiling `E_min + η dt ≤ Ē_m` (4.28), both in
    /// every stage (the finite-time `α` of (4.26) alone could step past `E_lb` in one period,
    /// and the period in which the robot crosses into the region still discharges, hence
    /// `k_e dt`; Algorithm 1 has no upper bound, and a robot pushed early would raise `E_min`
    /// past `E_max`). Outside, the ceiling is also `cap`, the rise the motion row can follow
    /// at the speed limit ([`follow_rate`]), never below the floor. When the coordination row
    /// conflicts with them, `η` goes as far its way as they allow.
    fn schedule(
        &mut self,
        input: &LinearInput<'_>,
        t_l: f64,
        inside: bool,
        dt: f64,
        cap: Option<f64>,
    ) -> (f64, Choice, Resolution) {
        let p = self.params;
        let floor = (p.battery.e_lb() + p.battery.k_e() * dt - input.e_min) / dt;
        let ceiling = (linear_e_m_bar(&p.battery, p.delta_t) - input.e_min) / dt;
        let upper = cap.map_or(ceiling, |c| ceiling.min(c)).max(floor);
        let c = self.coordinate(input, t_l, inside, dt, [floor, ceiling]);
        let (eta, resolution) = one_dimensional(c.barrier.gain[2], c.rhs(), floor, upper);
        (eta, c.choice, resolution)
    }

    /// Algorithm 1's row, or the pass behind a peer. A robot whose closest pair is a peer
    /// behind it, that needs `η` above the ceiling (4.28) to get further ahead, and whose gap
    /// to that peer is not opening (the peer is not moving later: at its floor, or held by its
    /// own closest pair) cannot restore `δ_t` in this order; Theorem 3's argument for the
    /// floor (the free neighbour does the work) has no free neighbour here. It passes behind
    /// that peer instead ([`pass_behind`]) until it is `δ_t` behind it, or until its floor
    /// stops it (then Algorithm 1 again). `bounds` are the floor and ceiling rates of `η`.
    fn coordinate(
        &mut self,
        input: &LinearInput<'_>,
        t_l: f64,
        inside: bool,
        dt: f64,
        bounds: [f64; 2],
    ) -> Coordination {
        let [floor, ceiling] = bounds;
        let p = self.params;
        let find = |id: &str| {
            input
                .peers
                .iter()
                .find(|q| q.id == id && counts(q, p.delta_t))
        };
        if let Some(q) = self.passing.as_deref().and_then(find) {
            let c = pass_behind(&p, t_l, q);
            // The row is η ≤ rhs/a (a < 0): below the floor, the robot cannot move later.
            let held = c.rhs() / c.barrier.gain[2] < floor;
            if !inside && !held && t_l - q.t_a < p.delta_t {
                self.last_pair = None;
                return c;
            }
        }
        self.passing = None;
        let c = algorithm_1(&p, &self.id, t_l, inside, input.e_min, input.peers);
        let last = self.last_pair.take();
        let Choice::Pair { peer, .. } = &c.choice else {
            return c;
        };
        let Some(q) = find(peer).filter(|q| q.t_a > t_l && !inside) else {
            return c;
        };
        let gap = q.t_a - t_l;
        let a = c.barrier.gain[2];
        let blocked = a > 0.0 && c.rhs() / a > ceiling;
        let stalled = last.is_some_and(|(id, g)| id == *peer && gap - g < STALLED_RATE * dt);
        self.last_pair = Some((peer.clone(), gap));
        if blocked && stalled {
            self.passing = Some(peer.clone());
            return pass_behind(&p, t_l, q);
        }
        c
    }
}

/// V/s, what the curvature of `ln D` can cost `h_s` over one step, as a rate: (4.51) is
/// the derivative, but the robot moves by chords of `|u| dt`, and a chord across the radial
/// direction lengthens `D` by up to `½ (|u| dt)²/D_min` beyond it (the Hessian of `ln D` is at
/// most `1/D²`), so `h_s` falls by up to `½ k_c (u_max dt)²/D_min²` per step that `β_h h_s`
/// would only recover afterwards. Near the rim, moving sideways, that settled `h_s` a fraction
/// of a millivolt below 0 (docs/fw-linear.md); charged up front it keeps `h_s ≥ 0` step by
/// step. `D_min = D − u_max dt`; 0 without a speed limit (no bound on the chord).
pub(super) fn step_curvature(p: &LinearParams, d: f64, dt: f64) -> f64 {
    let Some(u_max) = p.u_max else {
        return 0.0;
    };
    let chord = u_max * dt;
    let d_min = (d - chord).max(f64::MIN_POSITIVE);
    0.5 * p.gains.k_c * chord * chord / (d_min * d_min * dt)
}

/// The `η` pass, one-dimensional: the least `|η|` with `a η ≥ b` and `floor ≤ η ≤ upper`
/// (`floor ≤ upper`). If the row cannot be met within the bounds, the bound on its side
/// (`Relaxed { stage: 1 }`): the bounds are the energy guarantee and (4.28), the row only
/// the spacing.
fn one_dimensional(a: f64, b: f64, floor: f64, upper: f64) -> (f64, Resolution) {
    let (lo, hi) = if a > 0.0 {
        (floor.max(b / a), upper)
    } else if a < 0.0 {
        (floor, upper.min(b / a))
    } else if b <= 0.0 {
        (floor, upper)
    } else {
        (f64::INFINITY, f64::NEG_INFINITY)
    };
    if lo <= hi {
        let eta = 0.0f64.clamp(lo, hi);
        let passed = eta == 0.0 && b <= 0.0;
        let r = if passed {
            Resolution::PassedThrough
        } else {
            Resolution::Modified
        };
        return (eta, r);
    }
    let eta = if a < 0.0 {
        floor
    } else if a > 0.0 {
        upper
    } else {
        0.0f64.clamp(floor, upper)
    };
    (eta, Resolution::Relaxed { stage: 1 })
}

fn row(a: [f64; 3], rhs: f64, class: RowClass) -> Row {
    Row {
        a,
        rhs,
        class,
        stages: 0b01,
    }
}
