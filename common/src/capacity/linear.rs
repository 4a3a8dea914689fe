//! `n` identical robots with the linear battery (4.6) (thesis section 4.4.1).

use super::*;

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
