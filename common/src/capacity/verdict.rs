//! Verdicts: which limits of the schedule a requested separation breaks, and by how much.

use super::*;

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

pub(super) fn n(x: f64) -> String {
    display_number(x)
}

pub(super) fn robots_phrase(robots: u32) -> String {
    if robots == 1 {
        "1 robot".to_owned()
    } else {
        format!("{robots} robots")
    }
}

pub(super) fn delta_t_cr_violation(
    delta_t: f64,
    cr: f64,
    robots: u32,
    eq: &str,
) -> Option<Violation> {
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

pub(super) fn charge_within_violation(
    t_ch: f64,
    delta_t: f64,
    what: &str,
    eq: &str,
) -> Option<Violation> {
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

pub(super) fn t_ch_cr_violation(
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
pub(super) fn v_m_bar_violation(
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
