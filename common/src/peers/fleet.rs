//! The station capacity the fleet in view needs, for an over-capacity alarm.

use super::PeerTable;
use crate::capacity::exponential_delta_t_cr;
use crate::ids::RobotId;
use crate::wire::{Discharge, DischargeModel};

/// The capacity limit of ourselves plus the peers in the view.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetCapacity {
    /// `N`: ourselves and every peer in the view (charging peers share the station and
    /// count; quarantined or stale ones do not).
    pub robots: usize,
    /// s, `δ_t,cr = (min T_a,full + T_ch) / N` ((5.38); heterogeneous form (5.41): the fastest
    /// discharger sets the limit).
    pub delta_t_cr: f64,
    /// The robot with the smallest `T_a,full` (5.19); `None` for ourselves (also on ties).
    pub neediest: Option<RobotId>,
    /// That robot's discharge model.
    pub neediest_discharge: Discharge,
}

impl PeerTable {
    /// The capacity limit at `now` of ourselves (discharge `own`) and the peers in the view,
    /// each charging `t_ch` s.
    pub fn capacity(&self, now: f64, own: &Discharge, t_ch: f64) -> FleetCapacity {
        let mut robots = 1usize;
        let mut fastest = DischargeModel::from(*own).t_a_full();
        let mut neediest = None;
        let mut neediest_discharge = *own;
        for (robot, entry) in self.peers_in_view(now) {
            robots += 1;
            // The table refuses the other model: every peer here is exponential.
            let Some(d) = entry.estimate.discharge.exponential() else {
                continue;
            };
            let t = entry.estimate.discharge.t_a_full();
            if t < fastest {
                fastest = t;
                neediest = Some(robot.clone());
                neediest_discharge = *d;
            }
        }
        let n = u32::try_from(robots).unwrap_or(u32::MAX);
        FleetCapacity {
            robots,
            delta_t_cr: exponential_delta_t_cr(fastest, t_ch, n),
            neediest,
            neediest_discharge,
        }
    }
}
