//! Robots with their own `(k_e, k_b)` (Remark 9, (5.41)).

use super::*;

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
        crate::check::positive("v0", v0).map_err(BatteryError::from)?;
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
                    BatteryError::Value(_) | BatteryError::LowerBoundAboveFull { .. } => {
                        CapacityError::Battery(source)
                    }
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
