//! Queries and reports: what `homeward-station capacity` prints and the station publishes.

use super::*;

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
