//! The chapter-4 framework: a linear battery that charges in place, the energy and overcharge
//! barriers, and coordination of arrival times through `E_min` (Algorithm 1).
//!
//! * Battery (4.6): `Ė = −k_e` outside the charging region, `+k_ch` inside
//!   ([`LinearBattery`], Table 4.1 as [`TABLE_4_1`]).
//! * Energy barrier (4.7) `h_s = E − E_min − k_c ln(D/δ)` with the switching gain (4.13).
//! * Overcharge barrier (4.19) `h_ov = E_max − E + k_ov ln(D/δ)`.
//! * Their conflict (4.21)–(4.22), settled by Remark 2 ([`remark_2`]).
//! * Arrival time (4.12) `T_L ≈ (E − E_min)/k_e`, pairwise `h_cij` (4.43)/(4.45), the lower
//!   bound `h_L` (4.24)–(4.26) and Algorithm 1's choice between them ([`algorithm_1`]).
//!
//! Each barrier's drift is its worst case, as in the QP (4.53): `h_s` assumes the battery
//! discharges (`−k_e`) and `h_ov` that it charges (`+k_ch`) wherever the robot is, so either
//! row holds for the true battery too. [`LinearAgent::step`] solves the QP in two passes (see
//! there): `η` in closed form, then `u` through the shared [`SafetyFilter`].

mod agent;
#[cfg(test)]
mod tests;

pub use agent::{LinearAgent, LinearInput, LinearOutput};

use crate::agent::PeerView;
use crate::battery::LinearBattery;
pub use crate::battery::TABLE_4_1;
use crate::cbf::{Barrier, CbfError, ChargingStation, TieBreak};
use crate::check::{positive, require, ValueError};
use crate::wire::Phase;
use crate::Vec2;

/// Robots of the §4.5.1 simulation (Table 4.1's `n`).
pub const SECTION_4_5_1_ROBOTS: u32 = 7;
/// s, the separation of arrivals asked for in §4.5.1.
pub const SECTION_4_5_1_DELTA_T: f64 = 20.0;
/// m, the charging radius `δ` of §4.5.1.
pub const SECTION_4_5_1_RADIUS: f64 = 0.2;

/// Gains the thesis leaves unstated (Table 4.1 gives only the battery and `n`); the defaults
/// are our choice for the §4.5.1 setting, reasoned in `docs/fw-linear.md`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearGains {
    /// V, `k_c` of (4.7). Holding `h_s = 0` needs the radial speed `k_e D/k_c` (4.14), so
    /// `k_c ≥ k_e D_max/u_max` keeps the return within the speed limit. Default 0.2.
    pub k_c: f64,
    /// V, `k_ov` of (4.19). Ejecting a full robot from the rim needs the radial speed
    /// `k_ch δ/k_ov` (4.21b at `h_ov = 0`, `D = δ`), so with a speed limit
    /// `k_ov ≥ k_ch δ/u_max` ([`LinearParams::validate`]). Default 0.5.
    pub k_ov: f64,
    /// 1/s, `β_h` of (4.13), outside the region. Default 1.
    pub beta_h: f64,
    /// 1/s, `β_l` of (4.13), inside. `β_l h_s < k_e` holds the robot in; with `h_s ≤ 3.3 V`
    /// on a full battery, below `k_e/3.3 ≈ 0.0036` it stays until `h_ov` ejects it.
    /// Default 0.001.
    pub beta_l: f64,
    /// 1/s, `β_ov`, the linear class-K gain of `h_ov`. `h_ov` ejects the robot once
    /// `β_ov h_ov` falls to about `k_ch` (4.22), i.e. at `E ≈ E_max − k_ch/β_ov`: 5 lets it
    /// charge to within 0.1 V of `E_max`. Default 5.
    pub beta_ov: f64,
    /// `γ_h` of (4.46)–(4.47). Default 0.5.
    pub gamma_h: f64,
    /// `κ` of (4.26). Default 0.5.
    pub kappa: f64,
    /// `ρ ∈ [0, 1)` of (4.26) and (4.46). Default 0.5.
    pub rho: f64,
    /// 1/V, `k_p` of (4.24). Default 1.
    pub k_p: f64,
    /// s, `|T_Li − T_Lj|` below this is split by robot id (the log of (4.43) is undefined at
    /// a tie). Default 0.01.
    pub tie_floor: f64,
}

impl Default for LinearGains {
    fn default() -> Self {
        Self {
            k_c: 0.2,
            k_ov: 0.5,
            beta_h: 1.0,
            beta_l: 0.001,
            beta_ov: 5.0,
            gamma_h: 0.5,
            kappa: 0.5,
            rho: 0.5,
            k_p: 1.0,
            tie_floor: 0.01,
        }
    }
}

impl LinearGains {
    /// Every gain finite and > 0 (`ρ` in `[0, 1)`, `β_l < β_h` as Lemma 2 asks).
    pub fn validate(&self) -> Result<(), ValueError> {
        positive("k_c", self.k_c)?;
        positive("k_ov", self.k_ov)?;
        positive("beta_h", self.beta_h)?;
        positive("beta_l", self.beta_l)?;
        require(
            "beta_l",
            self.beta_l,
            self.beta_l < self.beta_h,
            "must be below beta_h (4.13)",
        )?;
        positive("beta_ov", self.beta_ov)?;
        positive("gamma_h", self.gamma_h)?;
        positive("kappa", self.kappa)?;
        require(
            "rho",
            self.rho,
            (0.0..1.0).contains(&self.rho),
            "must lie in [0, 1) (4.26)",
        )?;
        positive("k_p", self.k_p)?;
        positive("tie_floor", self.tie_floor)?;
        Ok(())
    }
}

/// Why the chapter-4 framework refused its parameters or a state.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinearError {
    #[error(transparent)]
    Value(#[from] ValueError),
    #[error(transparent)]
    Cbf(#[from] CbfError),
}

/// Everything one robot's chapter-4 layer needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearParams {
    pub battery: LinearBattery,
    pub station: ChargingStation,
    /// s, the separation of arrivals `δ_t`.
    pub delta_t: f64,
    pub gains: LinearGains,
    /// m/s, the speed limit as a cone in the QP; `None` for the thesis's `U = R²`.
    pub u_max: Option<f64>,
}

impl LinearParams {
    /// §4.5.1: Table 4.1, a station of radius 0.2 m at the origin, `δ_t` = 20 s, our gains.
    pub fn section_4_5_1(u_max: Option<f64>) -> Self {
        Self {
            battery: TABLE_4_1,
            station: ChargingStation {
                center: Vec2::zeros(),
                radius: SECTION_4_5_1_RADIUS,
            },
            delta_t: SECTION_4_5_1_DELTA_T,
            gains: LinearGains::default(),
            u_max,
        }
    }

    pub fn validate(&self) -> Result<(), LinearError> {
        ChargingStation::new(self.station.center, self.station.radius)?;
        positive("delta_t", self.delta_t)?;
        self.gains.validate()?;
        if let Some(u) = self.u_max {
            positive("u_max", u)?;
            let least = self.battery.k_ch() * self.station.radius / u;
            require(
                "k_ov",
                self.gains.k_ov,
                self.gains.k_ov >= least,
                "must be at least k_ch delta / u_max, or h_ov cannot eject a full robot (4.21b)",
            )?;
        }
        Ok(())
    }

    /// m/s, the radial speed that holds `h_s = 0` at distance `d` (4.14) with `h_s = 0`:
    /// `k_e d/k_c`. The return is feasible under `u_max` while this stays below it.
    pub fn holding_speed(&self, d: f64) -> f64 {
        self.battery.k_e() * d / self.gains.k_c
    }
}

/// `r = x − x_c` and `D`, refusing the centre, where `∇ ln D` is undefined.
fn offset(station: &ChargingStation, x: Vec2) -> Result<(Vec2, f64), CbfError> {
    crate::check::finite("position.x", x.x)?;
    crate::check::finite("position.y", x.y)?;
    let d = station.distance(x);
    station
        .outward(x)
        .map(|_| (x - station.center, d))
        .ok_or(CbfError::ZeroDistance { distance: d })
}

/// `h_s = E − E_min − k_c ln(D/δ)` (4.7) on `z = [u_x, u_y, η]`:
/// `ḣ_s = −k_e − η − (k_c/D²)(x − x_c)ᵀ u` (4.50), with the discharge as the worst-case drift.
pub fn energy_barrier(
    p: &LinearParams,
    x: Vec2,
    e: f64,
    e_min: f64,
) -> Result<Barrier, LinearError> {
    crate::check::finite("energy", e)?;
    crate::check::finite("e_min", e_min)?;
    let (r, d) = offset(&p.station, x)?;
    let k_c = p.gains.k_c;
    let g = -k_c / (d * d);
    Ok(Barrier {
        h: e - e_min - k_c * (d / p.station.radius).ln(),
        drift: -p.battery.k_e(),
        gain: [g * r.x, g * r.y, -1.0],
    })
}

/// `h_ov = E_max − E + k_ov ln(D/δ)` (4.19): `L_g h_ov = (k_ov/D²)(x − x_c)ᵀ` (4.20), drift
/// `−k_ch` (the battery charging, its worst case); `E_min` plays no part.
pub fn overcharge_barrier(p: &LinearParams, x: Vec2, e: f64) -> Result<Barrier, LinearError> {
    crate::check::finite("energy", e)?;
    let (r, d) = offset(&p.station, x)?;
    let k_ov = p.gains.k_ov;
    let g = k_ov / (d * d);
    Ok(Barrier {
        h: p.battery.e_max() - e + k_ov * (d / p.station.radius).ln(),
        drift: -p.battery.k_ch(),
        gain: [g * r.x, g * r.y, 0.0],
    })
}

/// `β` of (4.13): `β_h` outside the charging region, `β_l` inside (`D ≤ δ`).
pub fn switching_gain(g: &LinearGains, inside: bool) -> f64 {
    if inside {
        g.beta_l
    } else {
        g.beta_h
    }
}

/// The left-hand side of (4.22), generalised to the barriers' drifts: the two rows (4.21)
/// bound `(x − x_c)ᵀu/D²` from above by `(β h_s + L_f h_s)/k_c` and from below by
/// `−(β_ov h_ov + L_f h_ov)/k_ov`; a negative margin means no `u` satisfies both. With
/// `L_f h_s = −k_e`, `L_f h_ov = −k_ch` it is (4.22) itself.
pub fn conflict_margin(g: &LinearGains, beta: f64, s: &Barrier, ov: &Barrier) -> f64 {
    (beta * s.h + s.drift) / g.k_c + (g.beta_ov * ov.h + ov.drift) / g.k_ov
}

/// Which row gives way when (4.21a) and (4.21b) conflict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Yield {
    /// No conflict: both rows are in the QP.
    Neither,
    /// Inside the region: `h_s` (4.21a) yields and `h_ov` pushes the robot out.
    Energy,
    /// Outside the region: `h_ov` (4.21b) yields to the energy row.
    Overcharge,
}

/// Remark 2's rule for a conflict of (4.21a) and (4.21b): while the margin (4.22) is
/// non-negative both rows stay. Otherwise the row that cannot be broken by the battery where
/// the robot is gives way: inside, the battery charges, so `E ≥ E_min` holds without `h_s`
/// and `h_ov` takes over; outside it discharges, so `E ≤ E_max` holds without `h_ov`.
pub fn remark_2(inside: bool, margin: f64) -> Yield {
    if margin >= 0.0 {
        Yield::Neither
    } else if inside {
        Yield::Energy
    } else {
        Yield::Overcharge
    }
}

/// `α(h) = c · sign(h) |h|^ρ`, the class-K function of (4.26) and (4.46).
pub fn alpha_power(c: f64, rho: f64, h: f64) -> f64 {
    c * h.signum() * h.abs().powf(rho)
}

/// `h_cij = ln(|T_Li − T_Lj|/δ_t)` (4.43) with the decentralised gain of (4.45):
/// `ḣ_cij = −(T_Li − T_Lj)/(k_e |T_Li − T_Lj|²) η_i`, no drift (both `T_L` fall at 1 s/s).
/// A gap below `tie_floor` is replaced by `±tie_floor`, oriented by `tie`.
pub fn arrival_pair(
    k_e: f64,
    own_t_l: f64,
    peer_t_l: f64,
    delta_t: f64,
    tie_floor: f64,
    tie: TieBreak,
) -> Barrier {
    let diff = tie.gap(own_t_l - peer_t_l, tie_floor);
    Barrier {
        h: (diff.abs() / delta_t).ln(),
        drift: 0.0,
        gain: [0.0, 0.0, -1.0 / (k_e * diff)],
    }
}

/// `h_L = k_p (E_min − E_lb)` (4.24); `ḣ_L = k_p η` (4.25).
pub fn lower_bound(e_min: f64, e_lb: f64, k_p: f64) -> Barrier {
    Barrier {
        h: k_p * (e_min - e_lb),
        drift: 0.0,
        gain: [0.0, 0.0, k_p],
    }
}

/// Which barrier Algorithm 1 put in the QP.
#[derive(Debug, Clone, PartialEq)]
pub enum Choice {
    /// The pair with the closest arrival time (4.45): the peer and `h_c,min`.
    Pair { peer: String, h: f64 },
    /// The lower bound (4.25).
    LowerBound { h: f64 },
    /// Passing behind a peer it could not get ahead of ([`pass_behind`]): the peer and `h_p`.
    Pass { peer: String, h: f64 },
}

/// Algorithm 1's output: the barrier, its `α(h)` and which one it is.
#[derive(Debug, Clone, PartialEq)]
pub struct Coordination {
    pub barrier: Barrier,
    /// `α(h)` of the chosen barrier ((4.46) with `γ_ij` of (4.47), or (4.26)).
    pub alpha: f64,
    pub choice: Choice,
}

impl Coordination {
    /// The row `L_g h · z ≥ −α(h) − L_f h`.
    pub fn rhs(&self) -> f64 {
        -self.alpha - self.barrier.drift
    }
}

/// Whether a peer takes part: out of the station, or arrived less than `δ_t` ago (its `T_L`
/// then `t_arrived − now ≤ 0`), the same rule as FW1's spacing. A peer charging longer ago
/// would only sweep its rising `(E − E_min)/k_e` past everyone's arrival times. The rule
/// matters more here than in FW1: a robot may charge for less than `δ_t` (6.4 s against
/// 20 s in §4.5.1), and once gone its arrival must still hold back the next robot.
pub(crate) fn counts(peer: &PeerView<'_>, delta_t: f64) -> bool {
    peer.phase != Phase::Charging || (peer.t_a <= 0.0 && -peer.t_a < delta_t)
}

/// Algorithm 1: the pair with the least `h_cij` (4.43) over the peers, against
/// `h_L = k_p (E_min − E_lb)` (4.24); the pair's row (4.45) if its `h` is the smaller, else the
/// lower bound's (4.25). `γ_ij` is `γ_h` while this robot is out of the region, else 0
/// (4.47, see the body for why a charging peer keeps `γ_h`). The peers' `t_a` fields carry
/// their `T_L`, aged to now; a peer that arrived less than `δ_t` ago is `Charging` with
/// `t_a = t_arrived − now` whether or not it is still in the region.
pub fn algorithm_1(
    p: &LinearParams,
    own_id: &str,
    own_t_l: f64,
    own_inside: bool,
    e_min: f64,
    peers: &[PeerView<'_>],
) -> Coordination {
    let g = &p.gains;
    let lower = lower_bound(e_min, p.battery.e_lb(), g.k_p);
    let mut best: Option<(Barrier, &PeerView<'_>)> = None;
    for peer in peers.iter().filter(|q| counts(q, p.delta_t)) {
        let tie = TieBreak::from_ids(own_id, peer.id);
        let b = arrival_pair(
            p.battery.k_e(),
            own_t_l,
            peer.t_a,
            p.delta_t,
            g.tie_floor,
            tie,
        );
        if best.as_ref().is_none_or(|(m, _)| b.h < m.h) {
            best = Some((b, peer));
        }
    }
    match best {
        Some((b, peer)) if b.h < lower.h => {
            // (4.47) zeroes γ when either robot is in the region, because a charging robot's
            // (4.12) rises and can cross the other's (Theorem 2's proof). A charging peer's
            // T_L here is its arrival, `t_arrived − now`, which falls at 1 s/s like any
            // other: only the robot's own charging zeroes γ.
            let gamma = if own_inside { 0.0 } else { g.gamma_h };
            Coordination {
                alpha: alpha_power(gamma, g.rho, b.h),
                choice: Choice::Pair {
                    peer: peer.id.to_owned(),
                    h: b.h,
                },
                barrier: b,
            }
        }
        _ => Coordination {
            alpha: alpha_power(g.kappa, g.rho, lower.h),
            choice: Choice::LowerBound { h: lower.h },
            barrier: lower,
        },
    }
}

/// The row that takes a robot `δ_t` behind a peer it cannot get ahead of:
/// `h_p = (T_Li − T_Lj − δ_t)/δ_t`, decentralised like (4.45) (the peer's `η_j` dropped):
/// `ḣ_p = −η_i/(k_e δ_t)`, with `α = γ_h sign(h_p)|h_p|^ρ` (4.46). Unlike the log of (4.43) it
/// is defined through the tie, so the two robots can swap their order; lowering `E_min` only
/// raises `h_s`, so the pass never costs the energy guarantee.
pub fn pass_behind(p: &LinearParams, own_t_l: f64, peer: &PeerView<'_>) -> Coordination {
    let g = &p.gains;
    let h = (own_t_l - peer.t_a - p.delta_t) / p.delta_t;
    Coordination {
        barrier: Barrier {
            h,
            drift: 0.0,
            gain: [0.0, 0.0, -1.0 / (p.battery.k_e() * p.delta_t)],
        },
        alpha: alpha_power(g.gamma_h, g.rho, h),
        choice: Choice::Pass {
            peer: peer.id.to_owned(),
            h,
        },
    }
}

/// V/s, the fastest rise of `E_min` that the motion row can still follow from outside the
/// region: (4.50) with `u` at the speed limit straight home, `η ≤ β_h h_s + drift + k_c u_max/D`
/// (the drift `−k_e`, less what the step's chord costs). `None` without a speed limit (the
/// thesis's `U = R²`, where (4.52) always has a `u'`).
pub fn follow_rate(p: &LinearParams, s: &Barrier, d: f64) -> Option<f64> {
    p.u_max
        .map(|u| p.gains.beta_h * s.h + s.drift + p.gains.k_c * u / d)
}
