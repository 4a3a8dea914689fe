//! `N` identical robots with the exponential battery (5.6) (thesis section 5.6).

use super::*;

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
pub(super) fn exponential_verdict<'a>(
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
