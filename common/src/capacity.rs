//! Station capacity: how far apart arrivals can be, how long charging may take, and how many
//! robots one charging station can serve (thesis section 5.6 for the exponential model,
//! section 4.4.1 for the linear model).
//!
//! Everything here is a pure function of validated inputs:
//!
//! * [`ExponentialCapacity`]: `N` identical robots with the exponential battery (5.6).
//! * [`HeterogeneousCapacity`]: robots with their own `(k_e, k_b)`, a common `V0` and `V_lb`
//!   (Remark 9; (5.41) simplifies to: the fastest discharger sets the limit).
//! * [`LinearCapacity`]: `n` identical robots with the linear battery (4.6).
//!
//! Each answers the limits of its model and [checks](ExponentialCapacity::check) a requested
//! separation `δ_t`, returning a [`Verdict`] that lists every violated [`Limit`] with its
//! amount. [`capacity_report`] turns a [`CapacityQuery`] into the [`CapacityReport`] that the
//! `homeward-station capacity` command prints and the station service publishes.
//!
//! Times are in seconds, voltages in volts; the linear model's energy `E` is in the units of
//! its parameters.

use std::collections::BTreeSet;
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::battery::{BatteryError, ExponentialBattery, LinearBattery};
use crate::ids::RobotId;

// ---------------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------------

/// Why a capacity query was refused. Every variant names the offending parameter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CapacityError {
    /// A battery parameter or `v_lb` is invalid.
    #[error(transparent)]
    Battery(#[from] BatteryError),
    /// One robot's battery parameters of a heterogeneous fleet are invalid.
    #[error("robot `{id}`: {source}")]
    Robot {
        id: RobotId,
        #[source]
        source: BatteryError,
    },
    /// `robots` is zero (or a heterogeneous fleet lists no robot).
    #[error("`robots` must be at least 1 (got {got})")]
    Robots { got: u64 },
    /// `t_ch` is negative, NaN or infinite.
    #[error("`t_ch` must be a finite, non-negative time in seconds (got {value})")]
    ChargingTime { value: f64 },
    /// `delta_t` is zero, negative, NaN or infinite.
    #[error("`delta_t` must be a finite, positive time in seconds (got {value})")]
    Separation { value: f64 },
    /// A heterogeneous fleet's robot has a `v0` other than the fleet's (Remark 9 needs a
    /// common `V0`).
    #[error(
        "heterogeneous fleets need a common `v0`: robot `{id}` has v0 = {robot_v0} V, \
         the fleet {fleet_v0} V"
    )]
    V0Mismatch {
        id: RobotId,
        robot_v0: f64,
        fleet_v0: f64,
    },
    /// Two robots of a heterogeneous fleet share an id.
    #[error("robot id `{id}` appears more than once in the fleet")]
    DuplicateRobot { id: RobotId },
}

fn check_robots(robots: u64) -> Result<u32, CapacityError> {
    if robots == 0 {
        return Err(CapacityError::Robots { got: robots });
    }
    // More robots than a u32 holds is not a fleet; saturate rather than fail.
    Ok(u32::try_from(robots).unwrap_or(u32::MAX))
}

fn check_t_ch(t_ch: f64) -> Result<f64, CapacityError> {
    if t_ch.is_finite() && t_ch >= 0.0 {
        Ok(t_ch)
    } else {
        Err(CapacityError::ChargingTime { value: t_ch })
    }
}

/// Check a requested separation: finite and positive.
pub fn check_delta_t(delta_t: f64) -> Result<f64, CapacityError> {
    if delta_t.is_finite() && delta_t > 0.0 {
        Ok(delta_t)
    } else {
        Err(CapacityError::Separation { value: delta_t })
    }
}

// ---------------------------------------------------------------------------------------------
// The formulas
// ---------------------------------------------------------------------------------------------

/// Keep this share of `δ_t,cr` when the configured `δ_t` is more than the robots in view can
/// keep: the largest separation the station can still serve, with room for gossip delays.
pub const OVER_CAPACITY_SHARE: f64 = 0.95;

/// s, the separation to keep: `δ_t`, or [`OVER_CAPACITY_SHARE`] of `δ_t,cr` when `δ_t` is more
/// than the fleet can keep (energy first).
pub fn separation_kept(delta_t: f64, delta_t_cr: f64) -> f64 {
    if delta_t > delta_t_cr {
        OVER_CAPACITY_SHARE * delta_t_cr
    } else {
        delta_t
    }
}

/// Maximum separation for `robots` robots (5.38): `δ_t,cr = (T_a,full + T_ch) / N`.
/// With a heterogeneous fleet pass the fastest discharger's `T_a,full` (Remark 9, errata).
/// `robots` must be at least 1.
pub fn exponential_delta_t_cr(t_a_full: f64, t_ch: f64, robots: u32) -> f64 {
    (t_a_full + t_ch) / f64::from(robots)
}

/// Maximum charging time (5.40): `T_ch,cr = T_a,full / (N − 1)`; `None` for a single robot
/// (nobody else arrives while it charges).
pub fn exponential_t_ch_cr(t_a_full: f64, robots: u32) -> Option<f64> {
    (robots >= 2).then(|| t_a_full / f64::from(robots - 1))
}

/// Highest `V_m` the schedule needs, (5.37) at equality:
/// `V̄_m = V0 − k_b + e^{(N−1) k_e δ_t} (k_b + V_lb − V0)`: the `V_m` whose arrival from `V0`
/// comes `(N − 1) δ_t` before the arrival with `V_m = V_lb`.
pub fn exponential_v_m_bar(
    battery: &ExponentialBattery,
    v_lb: f64,
    robots: u32,
    delta_t: f64,
) -> f64 {
    battery.v_m_for_advance(v_lb, f64::from(robots.saturating_sub(1)) * delta_t)
}

/// Maximum separation for `n` robots with the linear model (4.32):
/// `δ_t,cr = (1 + k_e/k_ch)(E_max − E_lb) / (k_e [1 + (2 + k_e/k_ch)(n − 1)])`.
/// `robots` must be at least 1.
pub fn linear_delta_t_cr(battery: &LinearBattery, robots: u32) -> f64 {
    let r = battery.k_e() / battery.k_ch();
    let span = battery.e_max() - battery.e_lb();
    (1.0 + r) * span / (battery.k_e() * (1.0 + (2.0 + r) * f64::from(robots.saturating_sub(1))))
}

/// Highest `E_min` of the first robot to recharge (4.28), at equality:
/// `Ē_m = ((1 + k_e/k_ch) E_max + E_lb − δ_t k_e) / (2 + k_e/k_ch)`.
pub fn linear_e_m_bar(battery: &LinearBattery, delta_t: f64) -> f64 {
    let r = battery.k_e() / battery.k_ch();
    ((1.0 + r) * battery.e_max() + battery.e_lb() - delta_t * battery.k_e()) / (2.0 + r)
}

/// The largest `n` in `1..=hi` with `feasible(n)`, for a `feasible` that holds for all `n` up
/// to some point and for none after it; 0 if `feasible(1)` fails.
fn largest_feasible(hi: u32, feasible: impl Fn(u32) -> bool) -> u32 {
    if hi == 0 || !feasible(1) {
        return 0;
    }
    let (mut lo, mut hi) = (1u32, hi);
    // Invariant: feasible(lo); everything above `hi` infeasible.
    while lo < hi {
        let mid = lo + (hi - lo).div_ceil(2);
        if feasible(mid) {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    lo
}

/// A safe upper bracket for a robot count estimated as `x`: `floor(x) + 2`, within `u32`.
fn bracket(x: f64) -> u32 {
    if x.is_nan() || x < 0.0 {
        1
    } else {
        // `as` saturates for large and infinite values.
        (x.floor() as u32).saturating_add(2)
    }
}

// ---------------------------------------------------------------------------------------------
// Verdicts
// ---------------------------------------------------------------------------------------------

/// A limit of the schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Limit {
    /// `δ_t ≤ δ_t,cr` (5.38), (5.39); linear (4.32), (4.39).
    DeltaTCr,
    /// `T_ch ≤ δ_t`: the station is free again before the next arrival (section 5.6);
    /// linear: recharge time `(E_max − E_lb)/k_ch ≤ δ_t` (4.39).
    TChWithinDeltaT,
    /// `T_ch ≤ T_ch,cr` (5.40); linear: recharge time `≤ δ_t,cr` (4.33).
    TChCr,
    /// `V̄_m < V0`, i.e. `(N − 1) δ_t < T_a,full` (5.37): the earliest robot's arrival
    /// voltage must be below a full battery.
    VMBarBelowV0,
}

impl Limit {
    /// The key used in JSON, e.g. `delta_t_cr`.
    pub fn key(self) -> &'static str {
        match self {
            Limit::DeltaTCr => "delta_t_cr",
            Limit::TChWithinDeltaT => "t_ch_within_delta_t",
            Limit::TChCr => "t_ch_cr",
            Limit::VMBarBelowV0 => "v_m_bar_below_v0",
        }
    }
}

impl fmt::Display for Limit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.key())
    }
}

/// One violated limit: `value` should be at most `bound` (strictly below for
/// [`Limit::VMBarBelowV0`]) and is above it by `excess`, all in seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Violation {
    pub limit: Limit,
    /// The robot concerned, for per-robot limits of a heterogeneous fleet.
    pub robot: Option<RobotId>,
    pub value: f64,
    pub bound: f64,
    pub excess: f64,
    /// A sentence for operators, e.g. "delta_t 175 s exceeds delta_t,cr 171.31 s by 3.6946 s".
    pub message: String,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.limit, self.message)
    }
}

/// The outcome of a feasibility check: every violated limit, none when feasible.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Verdict {
    pub violations: Vec<Violation>,
}

impl Verdict {
    pub fn is_feasible(&self) -> bool {
        self.violations.is_empty()
    }

    /// Whether `limit` is among the violations.
    pub fn violates(&self, limit: Limit) -> bool {
        self.violations.iter().any(|v| v.limit == limit)
    }
}

/// Format a derived quantity for people: five significant digits (one decimal at least from
/// 1000 up), trailing zeros trimmed: `171.31`, `20.775`, `6.4`, `1174.1`, `0.0012`.
pub fn display_number(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let a = x.abs();
    let decimals = if a >= 1000.0 {
        1
    } else if a == 0.0 {
        0
    } else {
        (4 - a.log10().floor() as i32).clamp(1, 17) as usize
    };
    let s = format!("{x:.decimals$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        s
    };
    if s == "-0" {
        "0".to_owned()
    } else {
        s
    }
}

fn n(x: f64) -> String {
    display_number(x)
}

fn robots_phrase(robots: u32) -> String {
    if robots == 1 {
        "1 robot".to_owned()
    } else {
        format!("{robots} robots")
    }
}

fn delta_t_cr_violation(delta_t: f64, cr: f64, robots: u32, eq: &str) -> Option<Violation> {
    (delta_t > cr).then(|| Violation {
        limit: Limit::DeltaTCr,
        robot: None,
        value: delta_t,
        bound: cr,
        excess: delta_t - cr,
        message: format!(
            "delta_t {} s exceeds delta_t,cr {} s by {} s: {} cannot keep that separation {eq}",
            n(delta_t),
            n(cr),
            n(delta_t - cr),
            robots_phrase(robots)
        ),
    })
}

fn charge_within_violation(t_ch: f64, delta_t: f64, what: &str, eq: &str) -> Option<Violation> {
    (t_ch > delta_t).then(|| Violation {
        limit: Limit::TChWithinDeltaT,
        robot: None,
        value: t_ch,
        bound: delta_t,
        excess: t_ch - delta_t,
        message: format!(
            "{what} {} s exceeds delta_t {} s by {} s: the station would still be busy at the \
             next arrival {eq}",
            n(t_ch),
            n(delta_t),
            n(t_ch - delta_t)
        ),
    })
}

fn t_ch_cr_violation(
    t_ch: f64,
    cr: Option<f64>,
    robots: u32,
    what: &str,
    bound_name: &str,
    eq: &str,
) -> Option<Violation> {
    let cr = cr?;
    (t_ch > cr).then(|| Violation {
        limit: Limit::TChCr,
        robot: None,
        value: t_ch,
        bound: cr,
        excess: t_ch - cr,
        message: format!(
            "{what} {} s exceeds {bound_name} {} s by {} s for {} {eq}",
            n(t_ch),
            n(cr),
            n(t_ch - cr),
            robots_phrase(robots)
        ),
    })
}

/// `(N − 1) δ_t < T_a,full` for one battery, i.e. `V̄_m < V0` (5.37).
fn v_m_bar_violation(
    robot: Option<&RobotId>,
    battery: &ExponentialBattery,
    v_lb: f64,
    t_a_full: f64,
    robots: u32,
    delta_t: f64,
) -> Option<Violation> {
    let spread = f64::from(robots.saturating_sub(1)) * delta_t;
    (spread >= t_a_full).then(|| {
        let who = robot
            .map(|id| format!(" of robot `{id}`"))
            .unwrap_or_default();
        let v_m_bar = exponential_v_m_bar(battery, v_lb, robots, delta_t);
        // Far above V0 the number means nothing (it grows exponentially with N δ_t).
        let v_m_bar = if v_m_bar.is_finite() && v_m_bar <= 2.0 * battery.v0() {
            format!("{} V", n(v_m_bar))
        } else {
            "far above V0".to_owned()
        };
        Violation {
            limit: Limit::VMBarBelowV0,
            robot: robot.cloned(),
            value: spread,
            bound: t_a_full,
            excess: spread - t_a_full,
            message: format!(
                "(N-1) delta_t = {} s reaches T_a,full {} s{who} (by {} s): V_m,bar = {} \
                 would not be below V0 = {} V (5.37)",
                n(spread),
                n(t_a_full),
                n(spread - t_a_full),
                v_m_bar,
                n(battery.v0())
            ),
        }
    })
}

// ---------------------------------------------------------------------------------------------
// Homogeneous exponential fleet
// ---------------------------------------------------------------------------------------------

/// `N` identical robots with the exponential battery (5.6), charging `T_ch` each, arriving
/// with `V_m = V_lb` after the first cycle (Proposition 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExponentialCapacity {
    battery: ExponentialBattery,
    v_lb: f64,
    t_ch: f64,
    robots: u32,
    t_a_full: f64,
}

impl ExponentialCapacity {
    /// Validates `v_lb` against the battery (`V0 − k_b < V_lb < V0`), `t_ch` (finite, ≥ 0)
    /// and `robots` (≥ 1).
    pub fn new(
        battery: ExponentialBattery,
        v_lb: f64,
        t_ch: f64,
        robots: u64,
    ) -> Result<Self, CapacityError> {
        let v_lb = battery.check_lower_bound(v_lb)?;
        let t_ch = check_t_ch(t_ch)?;
        let robots = check_robots(robots)?;
        Ok(Self {
            battery,
            v_lb,
            t_ch,
            robots,
            // (5.19)
            t_a_full: battery.full_discharge_time(v_lb),
        })
    }

    pub fn battery(&self) -> &ExponentialBattery {
        &self.battery
    }
    pub fn v_lb(&self) -> f64 {
        self.v_lb
    }
    pub fn t_ch(&self) -> f64 {
        self.t_ch
    }
    pub fn robots(&self) -> u32 {
        self.robots
    }

    /// `T_a,full = T(V0, V_lb)` (5.19).
    pub fn t_a_full(&self) -> f64 {
        self.t_a_full
    }

    /// `δ_t,cr = (T_a,full + T_ch) / N` (5.38).
    pub fn delta_t_cr(&self) -> f64 {
        exponential_delta_t_cr(self.t_a_full, self.t_ch, self.robots)
    }

    /// `T_ch,cr = T_a,full / (N − 1)` (5.40); `None` for one robot.
    pub fn t_ch_cr(&self) -> Option<f64> {
        exponential_t_ch_cr(self.t_a_full, self.robots)
    }

    /// `V̄_m` for separation `delta_t` ((5.37) at equality).
    pub fn v_m_bar(&self, delta_t: f64) -> f64 {
        exponential_v_m_bar(&self.battery, self.v_lb, self.robots, delta_t)
    }

    /// The same fleet with another number of robots.
    pub fn with_robots(&self, robots: u32) -> Result<Self, CapacityError> {
        Self::new(self.battery, self.v_lb, self.t_ch, u64::from(robots))
    }

    /// Every limit violated by `robots` robots at separation `delta_t` (or, with no
    /// `delta_t`, by the charging time alone). `delta_t` must be finite and positive.
    pub fn check(&self, delta_t: Option<f64>) -> Result<Verdict, CapacityError> {
        let delta_t = delta_t.map(check_delta_t).transpose()?;
        Ok(self.verdict(self.robots, delta_t))
    }

    fn verdict(&self, robots: u32, delta_t: Option<f64>) -> Verdict {
        exponential_verdict(
            "(5.38)",
            self.t_a_full,
            self.t_ch,
            robots,
            delta_t,
            self.v_lb,
            std::iter::once((None, &self.battery, self.t_a_full)),
        )
    }

    /// The most robots this station serves at separation `delta_t`: the largest `N` with
    /// `δ_t ≤ δ_t,cr(N)` (5.39) for which every other limit holds too. 0 when even one robot
    /// does not fit (`T_ch > δ_t`, or `δ_t > T_a,full + T_ch`).
    pub fn max_robots(&self, delta_t: f64) -> Result<u32, CapacityError> {
        let delta_t = check_delta_t(delta_t)?;
        let hi = bracket((self.t_a_full + self.t_ch) / delta_t);
        Ok(largest_feasible(hi, |robots| {
            self.verdict(robots, Some(delta_t)).is_feasible()
        }))
    }

    /// The capacity report for this fleet and an optional requested separation.
    pub fn report(&self, delta_t: Option<f64>) -> Result<CapacityReport, CapacityError> {
        let verdict = self.check(delta_t)?;
        let max_robots = delta_t.map(|d| self.max_robots(d)).transpose()?;
        Ok(CapacityReport {
            model: CapacityModel::Exponential,
            robots: self.robots,
            v0: Some(self.battery.v0()),
            v_lb: Some(self.v_lb),
            k_e: Some(self.battery.k_e()),
            k_b: Some(self.battery.k_b()),
            k_ch: None,
            e_max: None,
            e_lb: None,
            t_a_full: self.t_a_full,
            delta_t_cr: self.delta_t_cr(),
            t_ch_cr: self.t_ch_cr(),
            t_ch: self.t_ch,
            delta_t,
            v_m_bar: delta_t.map(|d| self.v_m_bar(d)),
            e_m_bar: None,
            max_robots,
            feasible: verdict.is_feasible(),
            violations: verdict.violations,
            per_robot: None,
            neediest: None,
            slowest: None,
        })
    }
}

/// The limits of section 5.6 for `robots` robots, the neediest of which has `t_a_full_a`;
/// `members` are checked one by one for `V̄_m < V0`.
fn exponential_verdict<'a>(
    eq_cr: &str,
    t_a_full_a: f64,
    t_ch: f64,
    robots: u32,
    delta_t: Option<f64>,
    v_lb: f64,
    members: impl IntoIterator<Item = (Option<&'a RobotId>, &'a ExponentialBattery, f64)>,
) -> Verdict {
    let mut violations = Vec::new();
    if let Some(delta_t) = delta_t {
        let cr = exponential_delta_t_cr(t_a_full_a, t_ch, robots);
        violations.extend(delta_t_cr_violation(delta_t, cr, robots, eq_cr));
        violations.extend(charge_within_violation(
            t_ch,
            delta_t,
            "t_ch",
            "(section 5.6)",
        ));
    }
    violations.extend(t_ch_cr_violation(
        t_ch,
        exponential_t_ch_cr(t_a_full_a, robots),
        robots,
        "t_ch",
        "t_ch,cr",
        "(5.40)",
    ));
    if let Some(delta_t) = delta_t {
        for (id, battery, t_a_full) in members {
            violations.extend(v_m_bar_violation(
                id, battery, v_lb, t_a_full, robots, delta_t,
            ));
        }
    }
    Verdict { violations }
}

// ---------------------------------------------------------------------------------------------
// Heterogeneous exponential fleet
// ---------------------------------------------------------------------------------------------

/// One robot of a heterogeneous fleet: its id and its own battery fit.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotDischarge {
    pub id: RobotId,
    pub battery: ExponentialBattery,
}

/// Robots with their own `(k_e, k_b)`, a common `V0` and `V_lb`, charging `T_ch` each
/// (Remark 9). The fastest discharger `A` (smallest `T_a,full`, the neediest robot) sets the
/// limits; `Z` is the slowest discharger.
#[derive(Debug, Clone, PartialEq)]
pub struct HeterogeneousCapacity {
    v0: f64,
    v_lb: f64,
    t_ch: f64,
    members: Vec<(RobotDischarge, f64)>,
    neediest: usize,
    slowest: usize,
}

impl HeterogeneousCapacity {
    /// Validates that every robot has `v0` equal to the fleet's, that `v_lb` suits every
    /// robot's battery, that ids are unique, `t_ch` is finite and non-negative, and that there
    /// is at least one robot.
    pub fn new(
        v0: f64,
        v_lb: f64,
        t_ch: f64,
        robots: Vec<RobotDischarge>,
    ) -> Result<Self, CapacityError> {
        crate::battery::positive("v0", v0)?;
        let t_ch = check_t_ch(t_ch)?;
        check_robots(robots.len() as u64)?;
        let mut seen = BTreeSet::new();
        let mut members = Vec::with_capacity(robots.len());
        for robot in robots {
            if !seen.insert(robot.id.clone()) {
                return Err(CapacityError::DuplicateRobot { id: robot.id });
            }
            if robot.battery.v0() != v0 {
                return Err(CapacityError::V0Mismatch {
                    id: robot.id,
                    robot_v0: robot.battery.v0(),
                    fleet_v0: v0,
                });
            }
            if let Err(source) = robot.battery.check_lower_bound(v_lb) {
                // A `v_lb` that is bad for everyone is the fleet's error, not the robot's.
                return Err(match source {
                    BatteryError::NotFinite { .. }
                    | BatteryError::NotPositive { .. }
                    | BatteryError::LowerBoundAboveFull { .. } => CapacityError::Battery(source),
                    _ => CapacityError::Robot {
                        id: robot.id,
                        source,
                    },
                });
            }
            // (5.19) with the robot's own k_e, k_b.
            let t_a_full = robot.battery.full_discharge_time(v_lb);
            members.push((robot, t_a_full));
        }
        let mut neediest = 0;
        let mut slowest = 0;
        for (i, (_, t)) in members.iter().enumerate() {
            if *t < members[neediest].1 {
                neediest = i;
            }
            if *t > members[slowest].1 {
                slowest = i;
            }
        }
        Ok(Self {
            v0,
            v_lb,
            t_ch,
            members,
            neediest,
            slowest,
        })
    }

    pub fn v0(&self) -> f64 {
        self.v0
    }
    pub fn v_lb(&self) -> f64 {
        self.v_lb
    }
    pub fn t_ch(&self) -> f64 {
        self.t_ch
    }

    /// `N`, the number of robots in the fleet.
    pub fn robots(&self) -> u32 {
        u32::try_from(self.members.len()).unwrap_or(u32::MAX)
    }

    /// The robots and their `T_a,full` (5.19), in input order.
    pub fn members(&self) -> impl Iterator<Item = (&RobotDischarge, f64)> {
        self.members.iter().map(|(r, t)| (r, *t))
    }

    /// Robot `A`: the fastest discharger (smallest `T_a,full`; the first listed on ties).
    pub fn neediest(&self) -> &RobotDischarge {
        &self.members[self.neediest].0
    }

    /// Robot `Z`: the slowest discharger (largest `T_a,full`; the first listed on ties).
    pub fn slowest(&self) -> &RobotDischarge {
        &self.members[self.slowest].0
    }

    /// `T_a,full` of robot `A`, the one that sets the limits.
    pub fn t_a_full(&self) -> f64 {
        self.members[self.neediest].1
    }

    /// `T_a,full` of robot `Z`.
    pub fn t_a_full_slowest(&self) -> f64 {
        self.members[self.slowest].1
    }

    /// `δ_t,cr = (T_a,full,A + T_ch) / N` ((5.41) simplified).
    pub fn delta_t_cr(&self) -> f64 {
        exponential_delta_t_cr(self.t_a_full(), self.t_ch, self.robots())
    }

    /// `T_ch,cr = T_a,full,A / (N − 1)` ((5.40) for the neediest robot); `None` for one robot.
    pub fn t_ch_cr(&self) -> Option<f64> {
        exponential_t_ch_cr(self.t_a_full(), self.robots())
    }

    /// Each robot's `V̄_m` with its own `k_e`, `k_b` ((5.37) at equality), in input order.
    pub fn v_m_bars(&self, delta_t: f64) -> Vec<(RobotId, f64)> {
        self.members
            .iter()
            .map(|(r, _)| {
                let v = exponential_v_m_bar(&r.battery, self.v_lb, self.robots(), delta_t);
                (r.id.clone(), v)
            })
            .collect()
    }

    /// Every limit violated at separation `delta_t` (or by the charging time alone).
    pub fn check(&self, delta_t: Option<f64>) -> Result<Verdict, CapacityError> {
        let delta_t = delta_t.map(check_delta_t).transpose()?;
        Ok(self.verdict(self.robots(), delta_t))
    }

    fn verdict(&self, robots: u32, delta_t: Option<f64>) -> Verdict {
        exponential_verdict(
            "(5.41), Remark 9",
            self.t_a_full(),
            self.t_ch,
            robots,
            delta_t,
            self.v_lb,
            self.members
                .iter()
                .map(|(r, t)| (Some(&r.id), &r.battery, *t)),
        )
    }

    /// The most robots the station serves at separation `delta_t` when robot `A` is among
    /// them: the largest `N` with `δ_t ≤ (T_a,full,A + T_ch)/N` and every other limit.
    pub fn max_robots(&self, delta_t: f64) -> Result<u32, CapacityError> {
        let delta_t = check_delta_t(delta_t)?;
        let hi = bracket((self.t_a_full() + self.t_ch) / delta_t);
        Ok(largest_feasible(hi, |robots| {
            self.verdict(robots, Some(delta_t)).is_feasible()
        }))
    }

    /// The capacity report for this fleet and an optional requested separation.
    pub fn report(&self, delta_t: Option<f64>) -> Result<CapacityReport, CapacityError> {
        let verdict = self.check(delta_t)?;
        let max_robots = delta_t.map(|d| self.max_robots(d)).transpose()?;
        let per_robot: Vec<RobotCapacity> = self
            .members
            .iter()
            .map(|(r, t)| RobotCapacity {
                id: r.id.clone(),
                k_e: r.battery.k_e(),
                k_b: r.battery.k_b(),
                t_a_full: *t,
                v_m_bar: delta_t
                    .map(|d| exponential_v_m_bar(&r.battery, self.v_lb, self.robots(), d)),
            })
            .collect();
        // The highest V_m any robot's schedule needs.
        let v_m_bar =
            delta_t.and_then(|_| per_robot.iter().filter_map(|r| r.v_m_bar).reduce(f64::max));
        Ok(CapacityReport {
            model: CapacityModel::Exponential,
            robots: self.robots(),
            v0: Some(self.v0),
            v_lb: Some(self.v_lb),
            k_e: None,
            k_b: None,
            k_ch: None,
            e_max: None,
            e_lb: None,
            t_a_full: self.t_a_full(),
            delta_t_cr: self.delta_t_cr(),
            t_ch_cr: self.t_ch_cr(),
            t_ch: self.t_ch,
            delta_t,
            v_m_bar,
            e_m_bar: None,
            max_robots,
            feasible: verdict.is_feasible(),
            violations: verdict.violations,
            per_robot: Some(per_robot),
            neediest: Some(self.neediest().id.clone()),
            slowest: Some(self.slowest().id.clone()),
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Linear model (chapter 4)
// ---------------------------------------------------------------------------------------------

/// `n` identical robots with the linear battery (4.6), recharging continuously from `E_lb`
/// to `E_max` at `k_ch` (section 4.4.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearCapacity {
    battery: LinearBattery,
    robots: u32,
}

impl LinearCapacity {
    /// Validates `robots` (≥ 1); the battery is valid by construction.
    pub fn new(battery: LinearBattery, robots: u64) -> Result<Self, CapacityError> {
        Ok(Self {
            battery,
            robots: check_robots(robots)?,
        })
    }

    pub fn battery(&self) -> &LinearBattery {
        &self.battery
    }
    pub fn robots(&self) -> u32 {
        self.robots
    }

    /// Time to discharge from `E_max` to `E_lb`, `(E_max − E_lb)/k_e` (4.12).
    pub fn t_a_full(&self) -> f64 {
        self.battery
            .arrival_time(self.battery.e_max(), self.battery.e_lb())
    }

    /// Time to recharge from `E_lb` to `E_max`, `(E_max − E_lb)/k_ch`: the lower end of the
    /// window (4.39).
    pub fn recharge_time(&self) -> f64 {
        self.battery.recharge_time()
    }

    /// `δ_t,cr` (4.32).
    pub fn delta_t_cr(&self) -> f64 {
        linear_delta_t_cr(&self.battery, self.robots)
    }

    /// The longest recharge time the schedule allows, `δ_t,cr` (4.33); `None` for one robot.
    pub fn t_ch_cr(&self) -> Option<f64> {
        (self.robots >= 2).then(|| self.delta_t_cr())
    }

    /// `Ē_m` for separation `delta_t` (4.28).
    pub fn e_m_bar(&self, delta_t: f64) -> f64 {
        linear_e_m_bar(&self.battery, delta_t)
    }

    /// The window (4.39): `((E_max − E_lb)/k_ch, δ_t,cr)`; empty when the first exceeds the
    /// second.
    pub fn window(&self) -> (f64, f64) {
        (self.recharge_time(), self.delta_t_cr())
    }

    /// Every limit of (4.33), (4.39) violated at separation `delta_t` (or, with none, (4.33)).
    pub fn check(&self, delta_t: Option<f64>) -> Result<Verdict, CapacityError> {
        let delta_t = delta_t.map(check_delta_t).transpose()?;
        Ok(self.verdict(self.robots, delta_t))
    }

    fn verdict(&self, robots: u32, delta_t: Option<f64>) -> Verdict {
        let mut violations = Vec::new();
        let cr = linear_delta_t_cr(&self.battery, robots);
        let recharge = self.recharge_time();
        if let Some(delta_t) = delta_t {
            violations.extend(delta_t_cr_violation(delta_t, cr, robots, "(4.32), (4.39)"));
            violations.extend(charge_within_violation(
                recharge,
                delta_t,
                "recharge time (E_max - E_lb)/k_ch",
                "(4.39)",
            ));
        }
        violations.extend(t_ch_cr_violation(
            recharge,
            (robots >= 2).then_some(cr),
            robots,
            "recharge time (E_max - E_lb)/k_ch",
            "delta_t,cr",
            "(4.33)",
        ));
        Verdict { violations }
    }

    /// The most robots for separation `delta_t`: the largest `n` with
    /// `(E_max − E_lb)/k_ch ≤ δ_t ≤ δ_t,cr(n)` (4.39). 0 when the recharge takes longer than
    /// `δ_t` or `δ_t` exceeds even `δ_t,cr(1)`.
    pub fn max_robots(&self, delta_t: f64) -> Result<u32, CapacityError> {
        let delta_t = check_delta_t(delta_t)?;
        // (4.32) solved for n: n ≤ 1 + ((1 + r)(E_max − E_lb)/(k_e δ_t) − 1) / (2 + r).
        let r = self.battery.k_e() / self.battery.k_ch();
        let span = self.battery.e_max() - self.battery.e_lb();
        let estimate = 1.0 + ((1.0 + r) * span / (self.battery.k_e() * delta_t) - 1.0) / (2.0 + r);
        Ok(largest_feasible(bracket(estimate), |robots| {
            self.verdict(robots, Some(delta_t)).is_feasible()
        }))
    }

    /// The capacity report for this fleet and an optional requested separation.
    pub fn report(&self, delta_t: Option<f64>) -> Result<CapacityReport, CapacityError> {
        let verdict = self.check(delta_t)?;
        let max_robots = delta_t.map(|d| self.max_robots(d)).transpose()?;
        Ok(CapacityReport {
            model: CapacityModel::Linear,
            robots: self.robots,
            v0: None,
            v_lb: None,
            k_e: Some(self.battery.k_e()),
            k_b: None,
            k_ch: Some(self.battery.k_ch()),
            e_max: Some(self.battery.e_max()),
            e_lb: Some(self.battery.e_lb()),
            t_a_full: self.t_a_full(),
            delta_t_cr: self.delta_t_cr(),
            t_ch_cr: self.t_ch_cr(),
            t_ch: self.recharge_time(),
            delta_t,
            v_m_bar: None,
            e_m_bar: delta_t.map(|d| self.e_m_bar(d)),
            max_robots,
            feasible: verdict.is_feasible(),
            violations: verdict.violations,
            per_robot: None,
            neediest: None,
            slowest: None,
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Queries and reports
// ---------------------------------------------------------------------------------------------

/// The discharge side of an exponential-model fleet.
#[derive(Debug, Clone, PartialEq)]
pub enum FleetDischarge {
    /// `robots` identical robots with this battery.
    Homogeneous {
        battery: ExponentialBattery,
        robots: u64,
    },
    /// Robots with their own `(k_e, k_b)` and the common full voltage `v0` (Remark 9).
    Heterogeneous {
        v0: f64,
        robots: Vec<RobotDischarge>,
    },
}

/// Everything a capacity report is computed from.
#[derive(Debug, Clone, PartialEq)]
pub enum CapacityQuery {
    /// Exponential battery (chapter 5): charging takes `t_ch` seconds; arrivals end at `v_lb`.
    Exponential {
        fleet: FleetDischarge,
        v_lb: f64,
        t_ch: f64,
        delta_t: Option<f64>,
    },
    /// Linear battery (chapter 4).
    Linear {
        battery: LinearBattery,
        robots: u64,
        delta_t: Option<f64>,
    },
}

/// Build the capacity report for `query` (the CLI's `--json` output and the station's
/// published capacity).
pub fn capacity_report(query: &CapacityQuery) -> Result<CapacityReport, CapacityError> {
    match query {
        CapacityQuery::Exponential {
            fleet,
            v_lb,
            t_ch,
            delta_t,
        } => match fleet {
            FleetDischarge::Homogeneous { battery, robots } => {
                ExponentialCapacity::new(*battery, *v_lb, *t_ch, *robots)?.report(*delta_t)
            }
            FleetDischarge::Heterogeneous { v0, robots } => {
                HeterogeneousCapacity::new(*v0, *v_lb, *t_ch, robots.clone())?.report(*delta_t)
            }
        },
        CapacityQuery::Linear {
            battery,
            robots,
            delta_t,
        } => LinearCapacity::new(*battery, *robots)?.report(*delta_t),
    }
}

/// Which battery model a report uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CapacityModel {
    /// Exponential discharge, chapter 5.
    Exponential,
    /// Linear discharge and charge, chapter 4.
    Linear,
}

impl fmt::Display for CapacityModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CapacityModel::Exponential => "exponential",
            CapacityModel::Linear => "linear",
        })
    }
}

/// One robot of a heterogeneous fleet in a [`CapacityReport`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotCapacity {
    pub id: RobotId,
    pub k_e: f64,
    pub k_b: f64,
    /// `T(V0, V_lb)` of this robot (5.19), s.
    pub t_a_full: f64,
    /// This robot's `V̄_m` at the requested `δ_t` (5.37), V; `None` without a `δ_t`.
    pub v_m_bar: Option<f64>,
}

/// A station's capacity: the limits for its fleet and, when a separation was requested,
/// whether it is feasible. Times in seconds, voltages in volts. `None` fields serialise as
/// `null`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CapacityReport {
    pub model: CapacityModel,
    /// `N` (exponential) or `n` (linear).
    pub robots: u32,
    /// Inputs, exponential model: full voltage and lower bound (both fleet kinds), `k_e` and
    /// `k_b` (homogeneous fleets only; see `per_robot` otherwise).
    pub v0: Option<f64>,
    pub v_lb: Option<f64>,
    pub k_e: Option<f64>,
    pub k_b: Option<f64>,
    /// Inputs, linear model (`k_e` above is shared).
    pub k_ch: Option<f64>,
    pub e_max: Option<f64>,
    pub e_lb: Option<f64>,
    /// Full discharge time: `T(V0, V_lb)` (5.19) of the neediest robot, or
    /// `(E_max − E_lb)/k_e` (4.12).
    pub t_a_full: f64,
    /// Maximum separation, (5.38) / Remark 9 / (4.32).
    pub delta_t_cr: f64,
    /// Maximum charging time, (5.40) / (4.33); `None` for one robot.
    pub t_ch_cr: Option<f64>,
    /// Charging time `T_ch` (exponential) or recharge time `(E_max − E_lb)/k_ch` (linear).
    pub t_ch: f64,
    /// The requested separation, if any.
    pub delta_t: Option<f64>,
    /// `V̄_m` at `delta_t` (5.37), the highest over the robots of a heterogeneous fleet;
    /// `None` without `delta_t` or for the linear model.
    pub v_m_bar: Option<f64>,
    /// `Ē_m` at `delta_t` (4.28), linear model only.
    pub e_m_bar: Option<f64>,
    /// The most robots at `delta_t`; `None` without `delta_t`.
    pub max_robots: Option<u32>,
    /// No limit is violated (with no `delta_t`: the charging-time limits hold).
    pub feasible: bool,
    pub violations: Vec<Violation>,
    /// Heterogeneous fleets: every robot; `None` for homogeneous fleets.
    pub per_robot: Option<Vec<RobotCapacity>>,
    /// Heterogeneous fleets: robot `A` (fastest discharger) and robot `Z` (slowest).
    pub neediest: Option<RobotId>,
    pub slowest: Option<RobotId>,
}

// ---------------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    fn rel_close(got: f64, want: f64, rel: f64) -> bool {
        ((got - want) / want).abs() <= rel
    }

    fn assert_within_0_1_percent(got: f64, want: f64) {
        assert!(
            rel_close(got, want, 1e-3),
            "got {got}, want {want} within 0.1 %"
        );
    }

    fn battery(k_e: f64) -> ExponentialBattery {
        ExponentialBattery::new(8.1, 1.1911, k_e).expect("valid battery")
    }

    fn table_5_1() -> ExponentialCapacity {
        ExponentialCapacity::new(battery(0.0012), 7.2, 25.0, 7).expect("valid Table 5.1")
    }

    fn table_4_1() -> LinearCapacity {
        let b = LinearBattery::new(0.012, 0.5, 13.2, 10.0).expect("valid Table 4.1 battery");
        LinearCapacity::new(b, 7).expect("valid Table 4.1")
    }

    fn robot(id: &str, k_e: f64, k_b: f64) -> RobotDischarge {
        RobotDischarge {
            id: RobotId::new(id).expect("valid id"),
            battery: ExponentialBattery::new(8.1, k_b, k_e).expect("valid battery"),
        }
    }

    #[test]
    fn capacity_table_5_1() {
        let c = table_5_1();
        assert_within_0_1_percent(c.delta_t_cr(), 171.3);
        // (5.38) by hand.
        let t = (1.1911f64 / (1.1911 + 7.2 - 8.1)).ln() / 0.0012;
        assert!((c.t_a_full() - t).abs() < 1e-9);
        assert!((c.delta_t_cr() - (t + 25.0) / 7.0).abs() < 1e-9);
        // (5.40).
        let t_ch_cr = c.t_ch_cr().expect("defined for 7 robots");
        assert!((t_ch_cr - t / 6.0).abs() < 1e-9);
        assert!(c.check(None).expect("valid").is_feasible());
    }

    #[test]
    fn capacity_table_5_2() {
        let c = ExponentialCapacity::new(battery(0.00195), 7.2, 25.0, 7).expect("valid");
        assert_within_0_1_percent(c.delta_t_cr(), 106.8);
    }

    #[test]
    fn capacity_table_5_3() {
        let c = ExponentialCapacity::new(battery(0.00195), 7.2, 65.0, 3).expect("valid");
        assert_within_0_1_percent(c.delta_t_cr(), 262.5);
        assert_within_0_1_percent(c.delta_t_cr(), 262.3);
    }

    #[test]
    fn capacity_table_4_1_linear() {
        let c = table_4_1();
        assert_within_0_1_percent(c.delta_t_cr(), 20.77);
        assert!((c.recharge_time() - 6.4).abs() < 1e-12);
        assert_eq!(c.window().0, c.recharge_time());
        assert!(c.check(None).expect("valid").is_feasible());
        // (4.32) with n = 1 is the whole cycle: discharge plus recharge.
        let one = LinearCapacity::new(*c.battery(), 1).expect("valid");
        assert!((one.delta_t_cr() - (3.2 / 0.012 + 3.2 / 0.5)).abs() < 1e-9);
        assert_eq!(one.t_ch_cr(), None);
    }

    #[test]
    fn capacity_linear_window_and_max_robots() {
        let c = table_4_1();
        let ok = c.check(Some(15.0)).expect("valid");
        assert!(ok.is_feasible(), "{ok:?}");
        let low = c.check(Some(5.0)).expect("valid");
        assert!(low.violates(Limit::TChWithinDeltaT));
        assert!(!low.violates(Limit::DeltaTCr));
        let high = c.check(Some(21.0)).expect("valid");
        assert!(high.violates(Limit::DeltaTCr));
        // max_robots agrees with (4.32) at the boundary.
        for robots in 1..=12u32 {
            let cr = linear_delta_t_cr(c.battery(), robots);
            if cr < c.recharge_time() {
                continue;
            }
            assert_eq!(c.max_robots(cr).expect("valid"), robots, "n = {robots}");
            assert_eq!(
                c.max_robots(cr * (1.0 + 1e-9)).expect("valid"),
                robots - 1,
                "n = {robots}"
            );
        }
        // A recharge longer than δ_t: nobody fits.
        assert_eq!(c.max_robots(5.0).expect("valid"), 0);
        // Ē_m (4.28) stays between E_lb and E_max inside the window.
        let e = c.e_m_bar(c.delta_t_cr());
        assert!(e > 10.0 && e < 13.2, "{e}");
    }

    #[test]
    fn capacity_linear_t_ch_cr_is_4_33() {
        // A slow charger: recharge 3.2/0.05 = 64 s > δ_t,cr(7).
        let b = LinearBattery::new(0.012, 0.05, 13.2, 10.0).expect("valid");
        let c = LinearCapacity::new(b, 7).expect("valid");
        let v = c.check(None).expect("valid");
        assert!(v.violates(Limit::TChCr), "{v:?}");
        assert!(!c.report(None).expect("valid").feasible);
    }

    #[test]
    fn capacity_max_robots_consistent_with_delta_t_cr() {
        let c = table_5_1();
        for robots in 1..=12u32 {
            let cr = c.with_robots(robots).expect("valid").delta_t_cr();
            assert_eq!(c.max_robots(cr).expect("valid"), robots, "N = {robots}");
            assert_eq!(
                c.max_robots(cr * (1.0 + 1e-9)).expect("valid"),
                robots - 1,
                "N = {robots}"
            );
        }
        assert_eq!(c.max_robots(165.0).expect("valid"), 7);
        assert_eq!(c.max_robots(171.0).expect("valid"), 7);
        assert_eq!(c.max_robots(172.0).expect("valid"), 6);
        // t_ch > δ_t: no robot count works.
        assert_eq!(c.max_robots(20.0).expect("valid"), 0);
        // δ_t longer than a whole cycle.
        assert_eq!(c.max_robots(c.t_a_full() + 26.0).expect("valid"), 0);
        // A tiny δ_t does not overflow.
        let big = ExponentialCapacity::new(battery(0.0012), 7.2, 0.0, 1).expect("valid");
        assert!(big.max_robots(1e-3).expect("valid") > 1_000_000);
    }

    #[test]
    fn capacity_v_m_bar_spreads_arrivals_by_n_minus_1_delta_t() {
        let c = table_5_1();
        let b = c.battery();
        for delta_t in [50.0, 120.0, 165.0, c.delta_t_cr()] {
            let v_m_bar = c.v_m_bar(delta_t);
            assert!(v_m_bar > 7.2 && v_m_bar < 8.1, "{v_m_bar}");
            let spread = b.arrival_time(8.1, 7.2) - b.arrival_time(8.1, v_m_bar);
            assert!((spread - 6.0 * delta_t).abs() < 1e-6, "{spread}");
        }
        // V̄_m from (5.37) at equality.
        let d = 165.0;
        let expected = 8.1 - 1.1911 + (6.0f64 * 0.0012 * d).exp() * (1.1911 + 7.2 - 8.1);
        assert!((c.v_m_bar(d) - expected).abs() < 1e-12);
        // One robot: V̄_m = V_lb.
        let one = c.with_robots(1).expect("valid");
        assert!((one.v_m_bar(100.0) - 7.2).abs() < 1e-12);
    }

    #[test]
    fn capacity_feasibility_verdicts() {
        let c = table_5_1();
        assert!(c.check(Some(165.0)).expect("valid").is_feasible());
        assert!(c.check(Some(c.delta_t_cr())).expect("valid").is_feasible());

        let v = c.check(Some(175.0)).expect("valid");
        assert_eq!(v.violations.len(), 1, "{v:?}");
        let x = &v.violations[0];
        assert_eq!(x.limit, Limit::DeltaTCr);
        assert_eq!(x.value, 175.0);
        assert!((x.bound - c.delta_t_cr()).abs() < 1e-12);
        assert!((x.excess - (175.0 - c.delta_t_cr())).abs() < 1e-12);
        assert!(
            x.message
                .starts_with("delta_t 175 s exceeds delta_t,cr 171.31 s by 3.69"),
            "{}",
            x.message
        );

        // t_ch 30 s > δ_t 25 s.
        let c30 = ExponentialCapacity::new(battery(0.0012), 7.2, 30.0, 7).expect("valid");
        let v = c30.check(Some(25.0)).expect("valid");
        assert!(v.violates(Limit::TChWithinDeltaT), "{v:?}");
        let x = v
            .violations
            .iter()
            .find(|x| x.limit == Limit::TChWithinDeltaT)
            .expect("present");
        assert!((x.excess - 5.0).abs() < 1e-12);
        assert!(
            x.message
                .starts_with("t_ch 30 s exceeds delta_t 25 s by 5 s"),
            "{}",
            x.message
        );

        // t_ch above t_ch,cr = 1174/6 ≈ 195.7 s, reported even with no δ_t.
        let slow = ExponentialCapacity::new(battery(0.0012), 7.2, 200.0, 7).expect("valid");
        let v = slow.check(None).expect("valid");
        assert!(v.violates(Limit::TChCr), "{v:?}");
        assert!(!slow.report(None).expect("valid").feasible);
        // ... and everything at once.
        let v = slow.check(Some(197.0)).expect("valid");
        assert!(v.violates(Limit::TChCr));
        assert!(v.violates(Limit::TChWithinDeltaT));
        assert!(v.violates(Limit::DeltaTCr));
        // One robot has no t_ch,cr.
        let lone = ExponentialCapacity::new(battery(0.0012), 7.2, 2000.0, 1).expect("valid");
        assert_eq!(lone.t_ch_cr(), None);
        assert!(lone.check(None).expect("valid").is_feasible());
    }

    #[test]
    fn capacity_v_m_bar_must_stay_below_v0() {
        // t_ch = δ_t = δ_t,cr puts (N-1)δ_t exactly at T_a,full: V̄_m would equal V0.
        // With two robots every step is exact: t_ch = T, δ_t,cr = 2T/2 = T = t_ch,cr.
        let c = table_5_1();
        let t = c.t_a_full();
        let edge = ExponentialCapacity::new(*c.battery(), 7.2, t, 2).expect("valid");
        assert_eq!(edge.delta_t_cr(), t);
        let v = edge.check(Some(t)).expect("valid");
        assert_eq!(v.violations.len(), 1, "{v:?}");
        assert!(v.violates(Limit::VMBarBelowV0), "{v:?}");
        assert_eq!(edge.max_robots(t).expect("valid"), 1);
        // Well inside the limits it holds.
        assert!(!c
            .check(Some(165.0))
            .expect("valid")
            .violates(Limit::VMBarBelowV0));
        // Far beyond: reported along with δ_t,cr.
        let v = c.check(Some(300.0)).expect("valid");
        assert!(v.violates(Limit::VMBarBelowV0) && v.violates(Limit::DeltaTCr));
        let x = v
            .violations
            .iter()
            .find(|x| x.limit == Limit::VMBarBelowV0)
            .expect("present");
        assert!((x.value - 1800.0).abs() < 1e-9);
        assert!((x.bound - c.t_a_full()).abs() < 1e-12);
        // V̄_m < V0 ⇔ (N-1) δ_t < T_a,full.
        assert!(c.v_m_bar(300.0) > 8.1);
    }

    #[test]
    fn capacity_heterogeneous_identical_equals_homogeneous() {
        let robots: Vec<_> = (0..7)
            .map(|i| robot(&format!("r{i}"), 0.0012, 1.1911))
            .collect();
        let h = HeterogeneousCapacity::new(8.1, 7.2, 25.0, robots).expect("valid");
        let c = table_5_1();
        assert_eq!(h.robots(), 7);
        assert_eq!(h.t_a_full(), c.t_a_full());
        assert_eq!(h.delta_t_cr(), c.delta_t_cr());
        assert_eq!(h.t_ch_cr(), c.t_ch_cr());
        for (_, v) in h.v_m_bars(165.0) {
            assert_eq!(v, c.v_m_bar(165.0));
        }
        assert_eq!(
            h.max_robots(165.0).expect("valid"),
            c.max_robots(165.0).expect("valid")
        );
        for d in [None, Some(165.0), Some(175.0), Some(300.0)] {
            let hv = h.check(d).expect("valid");
            let cv = c.check(d).expect("valid");
            assert_eq!(hv.is_feasible(), cv.is_feasible(), "{d:?}");
            let hl: BTreeSet<_> = hv.violations.iter().map(|v| v.limit.key()).collect();
            let cl: BTreeSet<_> = cv.violations.iter().map(|v| v.limit.key()).collect();
            assert_eq!(hl, cl, "{d:?}");
        }
        let hr = h.report(Some(165.0)).expect("valid");
        let cr = c.report(Some(165.0)).expect("valid");
        assert_eq!(hr.delta_t_cr, cr.delta_t_cr);
        assert_eq!(hr.v_m_bar, cr.v_m_bar);
        assert_eq!(hr.max_robots, cr.max_robots);
        assert_eq!(hr.per_robot.as_ref().map(Vec::len), Some(7));
    }

    #[test]
    fn capacity_heterogeneous_uses_fastest_discharger() {
        let robots = vec![
            robot("slow", 0.0010, 1.1911),
            robot("mid", 0.0012, 1.1911),
            robot("fast", 0.00195, 1.1911),
            robot("wide", 0.0012, 1.3),
        ];
        let h = HeterogeneousCapacity::new(8.1, 7.2, 25.0, robots).expect("valid");
        assert_eq!(h.neediest().id.as_str(), "fast");
        assert_eq!(h.slowest().id.as_str(), "slow");
        let t_fast = battery(0.00195).full_discharge_time(7.2);
        assert!((h.t_a_full() - t_fast).abs() < 1e-9);
        assert!((h.delta_t_cr() - (t_fast + 25.0) / 4.0).abs() < 1e-9);
        assert!((h.t_ch_cr().expect("defined") - t_fast / 3.0).abs() < 1e-9);
        // Each robot's V̄_m uses its own k_e, k_b: spread (N-1)δ_t on its own battery.
        let d = 100.0;
        let report = h.report(Some(d)).expect("valid");
        let per = report.per_robot.as_ref().expect("heterogeneous");
        for (r, (id, v)) in per.iter().zip(h.v_m_bars(d)) {
            assert_eq!(r.id, id);
            assert_eq!(r.v_m_bar, Some(v));
            let (m, _) = h.members().find(|(m, _)| m.id == id).expect("member");
            let spread = m.battery.arrival_time(8.1, 7.2) - m.battery.arrival_time(8.1, v);
            assert!((spread - 3.0 * d).abs() < 1e-6);
        }
        let highest = per
            .iter()
            .filter_map(|r| r.v_m_bar)
            .fold(f64::MIN, f64::max);
        assert_eq!(report.v_m_bar, Some(highest));
        assert_eq!(report.neediest.as_ref().map(RobotId::as_str), Some("fast"));
        assert_eq!(report.slowest.as_ref().map(RobotId::as_str), Some("slow"));
        // A δ_t fine for the slow robots but not for the fast one is refused.
        let slow_only = ExponentialCapacity::new(battery(0.0010), 7.2, 25.0, 4).expect("valid");
        let d = 0.5 * (h.delta_t_cr() + slow_only.delta_t_cr());
        assert!(slow_only.check(Some(d)).expect("valid").is_feasible());
        let v = h.check(Some(d)).expect("valid");
        assert!(v.violates(Limit::DeltaTCr), "{v:?}");
        // V̄_m violation names the robot.
        let v = h.check(Some(h.t_a_full() / 3.0 + 1.0)).expect("valid");
        let x = v
            .violations
            .iter()
            .find(|x| x.limit == Limit::VMBarBelowV0)
            .expect("present");
        assert_eq!(x.robot.as_ref().map(RobotId::as_str), Some("fast"));
        assert!(x.message.contains("robot `fast`"), "{}", x.message);
    }

    #[test]
    fn capacity_invalid_inputs_are_named() {
        let b = battery(0.0012);
        assert_eq!(
            ExponentialCapacity::new(b, 7.2, 25.0, 0),
            Err(CapacityError::Robots { got: 0 })
        );
        assert!(matches!(
            ExponentialCapacity::new(b, 7.2, -1.0, 7),
            Err(CapacityError::ChargingTime { .. })
        ));
        assert!(matches!(
            ExponentialCapacity::new(b, 7.2, f64::INFINITY, 7),
            Err(CapacityError::ChargingTime { .. })
        ));
        assert!(ExponentialCapacity::new(b, 7.2, 0.0, 7).is_ok());
        assert!(matches!(
            ExponentialCapacity::new(b, 6.5, 25.0, 7),
            Err(CapacityError::Battery(
                BatteryError::LowerBoundBelowFloor { .. }
            ))
        ));
        assert!(matches!(
            ExponentialCapacity::new(b, 8.5, 25.0, 7),
            Err(CapacityError::Battery(
                BatteryError::LowerBoundAboveFull { .. }
            ))
        ));
        let c = table_5_1();
        for bad in [0.0, -5.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                c.check(Some(bad)),
                Err(CapacityError::Separation { .. })
            ));
            assert!(matches!(
                c.max_robots(bad),
                Err(CapacityError::Separation { .. })
            ));
        }
        let lin = LinearBattery::new(0.012, 0.5, 13.2, 10.0).expect("valid");
        assert_eq!(
            LinearCapacity::new(lin, 0),
            Err(CapacityError::Robots { got: 0 })
        );
        // Heterogeneous.
        assert_eq!(
            HeterogeneousCapacity::new(8.1, 7.2, 25.0, vec![]),
            Err(CapacityError::Robots { got: 0 })
        );
        let other_v0 = RobotDischarge {
            id: RobotId::new("odd").expect("valid"),
            battery: ExponentialBattery::new(8.4, 1.1911, 0.0012).expect("valid"),
        };
        let err =
            HeterogeneousCapacity::new(8.1, 7.2, 25.0, vec![robot("a", 0.0012, 1.1911), other_v0])
                .expect_err("v0 differs");
        assert!(matches!(&err, CapacityError::V0Mismatch { id, .. } if id.as_str() == "odd"));
        assert!(err.to_string().contains("robot `odd`"), "{err}");
        assert!(matches!(
            HeterogeneousCapacity::new(
                8.1,
                7.2,
                25.0,
                vec![robot("a", 0.0012, 1.1911), robot("a", 0.001, 1.1911)]
            ),
            Err(CapacityError::DuplicateRobot { .. })
        ));
        // k_b too small for v_lb on one robot only: that robot is named.
        let err = HeterogeneousCapacity::new(
            8.1,
            7.2,
            25.0,
            vec![robot("a", 0.0012, 1.1911), robot("thin", 0.0012, 0.8)],
        )
        .expect_err("floor above v_lb");
        assert!(matches!(
            &err,
            CapacityError::Robot { id, source: BatteryError::LowerBoundBelowFloor { .. } }
                if id.as_str() == "thin"
        ));
        assert!(matches!(
            HeterogeneousCapacity::new(8.1, -7.2, 25.0, vec![robot("a", 0.0012, 1.1911)]),
            Err(CapacityError::Battery(BatteryError::NotPositive {
                name: "v_lb",
                ..
            }))
        ));
        assert!(matches!(
            HeterogeneousCapacity::new(f64::NAN, 7.2, 25.0, vec![robot("a", 0.0012, 1.1911)]),
            Err(CapacityError::Battery(BatteryError::NotFinite {
                name: "v0",
                ..
            }))
        ));
        assert!(matches!(
            HeterogeneousCapacity::new(8.1, 7.2, -3.0, vec![robot("a", 0.0012, 1.1911)]),
            Err(CapacityError::ChargingTime { .. })
        ));
        // Messages name the parameter.
        assert!(CapacityError::Robots { got: 0 }
            .to_string()
            .contains("`robots`"));
        assert!(CapacityError::ChargingTime { value: -1.0 }
            .to_string()
            .contains("`t_ch`"));
        assert!(CapacityError::Separation { value: 0.0 }
            .to_string()
            .contains("`delta_t`"));
    }

    #[test]
    fn capacity_report_json_shape() {
        let query = CapacityQuery::Exponential {
            fleet: FleetDischarge::Homogeneous {
                battery: battery(0.0012),
                robots: 7,
            },
            v_lb: 7.2,
            t_ch: 25.0,
            delta_t: None,
        };
        let report = capacity_report(&query).expect("valid");
        let json = serde_json::to_value(&report).expect("serialises");
        assert_eq!(json["model"], "exponential");
        assert_eq!(json["robots"], 7);
        assert!(json["delta_t"].is_null());
        assert!(json["v_m_bar"].is_null());
        assert!(json["max_robots"].is_null());
        assert!(json["per_robot"].is_null());
        assert_eq!(json["feasible"], true);
        assert_eq!(json["violations"], serde_json::json!([]));
        let cr = json["delta_t_cr"].as_f64().expect("number");
        assert_within_0_1_percent(cr, 171.3);

        let query = CapacityQuery::Exponential {
            fleet: FleetDischarge::Homogeneous {
                battery: battery(0.0012),
                robots: 7,
            },
            v_lb: 7.2,
            t_ch: 25.0,
            delta_t: Some(180.0),
        };
        let report = capacity_report(&query).expect("valid");
        assert!(!report.feasible);
        assert_eq!(report.max_robots, Some(6));
        let json = serde_json::to_value(&report).expect("serialises");
        assert_eq!(json["violations"][0]["limit"], "delta_t_cr");
        for key in ["value", "bound", "excess", "message"] {
            assert!(!json["violations"][0][key].is_null(), "{key}");
        }
        let back: CapacityReport = serde_json::from_value(json).expect("round trip");
        assert_eq!(back, report);

        let lin = CapacityQuery::Linear {
            battery: LinearBattery::new(0.012, 0.5, 13.2, 10.0).expect("valid"),
            robots: 7,
            delta_t: Some(15.0),
        };
        let report = capacity_report(&lin).expect("valid");
        assert_eq!(report.model, CapacityModel::Linear);
        assert_eq!(report.v_m_bar, None);
        assert!(report.e_m_bar.is_some());
        assert!((report.t_ch - 6.4).abs() < 1e-12);
        let json = serde_json::to_string(&report).expect("serialises");
        assert!(json.contains("\"model\":\"linear\""), "{json}");

        let het = CapacityQuery::Exponential {
            fleet: FleetDischarge::Heterogeneous {
                v0: 8.1,
                robots: vec![robot("a", 0.0012, 1.1911), robot("b", 0.00195, 1.1911)],
            },
            v_lb: 7.2,
            t_ch: 25.0,
            delta_t: Some(100.0),
        };
        let report = capacity_report(&het).expect("valid");
        let json = serde_json::to_value(&report).expect("serialises");
        assert_eq!(json["neediest"], "b");
        assert_eq!(json["slowest"], "a");
        assert_eq!(json["per_robot"][1]["id"], "b");
        let back: CapacityReport = serde_json::from_value(json).expect("round trip");
        assert_eq!(back, report);
    }

    #[test]
    fn capacity_display_number() {
        assert_eq!(display_number(171.3054), "171.31");
        assert_eq!(display_number(20.775005), "20.775");
        assert_eq!(display_number(7.97341), "7.9734");
        assert_eq!(display_number(123456.78), "123456.8");
        assert_eq!(display_number(6.4), "6.4");
        assert_eq!(display_number(25.0), "25");
        assert_eq!(display_number(1174.08), "1174.1");
        assert_eq!(display_number(0.0012), "0.0012");
        assert_eq!(display_number(-0.00001), "-0.00001");
        assert_eq!(display_number(0.0), "0");
    }
}
