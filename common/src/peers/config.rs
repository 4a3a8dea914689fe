//! Settings of the peer table.

use std::collections::BTreeSet;

use crate::ids::RobotId;
use crate::wire::ModelKind;

/// The fleet's station and top speed, for the reachability check of peers' positions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeerSite {
    /// m, the station centre.
    pub center: [f64; 2],
    /// m, its charging radius `δ`.
    pub radius: f64,
    /// m/s, no robot of the fleet drives faster (the speed limit `u_max`).
    pub max_speed: f64,
}

/// The default of [`PeerTableConfig::max_robots`].
pub const DEFAULT_MAX_ROBOTS: usize = 256;

/// Settings of the table. Times on the fleet clock, seconds. [`Default`] gives the values
/// listed on each field; the agent sets them from its own configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct PeerTableConfig {
    /// s, an estimate older than this (`now − stamp`) is stale: it leaves the view, and a new
    /// incarnation of its robot is accepted as a restart. > 0. Default 1 s (five periods of
    /// 5 Hz gossip).
    pub max_age: f64,
    /// s, an estimate stamped more than this ahead of `now` is refused. ≥ 0. Default 1 s.
    pub max_future: f64,
    /// Peers are in the view only while their liveliness token is up. Default true.
    pub require_liveliness: bool,
    /// If set, only these robots are accepted ([`Reject::UnknownRobot`] otherwise).
    /// Default none.
    ///
    /// [`Reject::UnknownRobot`]: super::Reject::UnknownRobot
    pub members: Option<BTreeSet<RobotId>>,
    /// The most robots the table holds (estimates, and liveliness tokens apart). A new robot
    /// beyond it first displaces the longest-silent stale one that holds no token, else is
    /// refused ([`Reject::TableFull`]): a flood of invented ids cannot grow memory or the
    /// step's work. ≥ 1. Default 256.
    ///
    /// [`Reject::TableFull`]: super::Reject::TableFull
    pub max_robots: usize,
    /// Estimates, a `seq` may run this far ahead of the last accepted one at no elapsed time
    /// (bursts, reordering). Default 64.
    pub seq_slack: u64,
    /// Estimates per fleet second a peer can publish at most; with `seq_slack` it bounds how
    /// far `seq` may have advanced since the last accepted estimate arrived. Default 50 /s.
    pub max_seq_rate: f64,
    /// s, how far a reported `T_a` may be from the arrival time (5.20) of its own voltage,
    /// `V_m` and discharge model (plus 1e-6 of `|T_a|` for rounding). Default 0.5 s.
    pub t_a_tolerance: f64,
    /// s of stamps, the span over which a peer's voltage must have run down. Default 60 s.
    pub check_window: f64,
    /// The least fraction of a window that the voltage drop must be worth in model time
    /// before the peer is suspected of not discharging. Dimensionless, in (0, 1]. Default
    /// 0.25 (a battery four times slower than its model).
    pub min_discharge_ratio: f64,
    /// s, how much longer than its own `T_a,full` (5.19) a peer may stay returning.
    /// Default 60 s.
    pub overdue_slack: f64,
    /// s, the first quarantine of a robot; each further offence doubles it, up to 16 times.
    /// Default 60 s.
    pub quarantine: f64,
    /// The station and the fleet's top speed; `None` (default): positions are not judged.
    pub station: Option<PeerSite>,
    /// The battery model the fleet runs; estimates of the other are refused
    /// ([`Reject::OtherModel`]). Default exponential (FW1).
    ///
    /// [`Reject::OtherModel`]: super::Reject::OtherModel
    pub model: ModelKind,
    /// s, how long after its arrival a peer that has left the station still shows that
    /// arrival in the view (`Charging`, `t_a = t_arrived − now`): chapter 4's stays are shorter
    /// than `δ_t`, and the next robot must still keep `δ_t` from the arrival. `None`
    /// (default, FW1): the arrival is shown only while the peer charges.
    pub keep_arrival: Option<f64>,
}

impl Default for PeerTableConfig {
    fn default() -> Self {
        Self {
            max_age: 1.0,
            max_future: 1.0,
            require_liveliness: true,
            members: None,
            max_robots: DEFAULT_MAX_ROBOTS,
            seq_slack: 64,
            max_seq_rate: 50.0,
            t_a_tolerance: 0.5,
            check_window: 60.0,
            min_discharge_ratio: 0.25,
            overdue_slack: 60.0,
            quarantine: 60.0,
            station: None,
            model: ModelKind::Exponential,
            keep_arrival: None,
        }
    }
}
