//! Rival incarnations: a robot id claimed by two processes.
//!
//! The table follows one incarnation per robot id, the first it accepted (or the restart that
//! replaced it). A second live incarnation is refused as that robot's estimate (and reported as
//! a duplicate), but it may be a second physical robot with a mis-configured id, heading for
//! the same station, or the real robot behind an impostor that spoke first. Leaving it out of
//! the view would make the fleet blind to it, so it is followed as a rival stream: the same
//! ordering, time and plausibility rules as any peer, in the view while fresh, alive and not
//! quarantined. A phantom only adds a coordination row and a robot to the capacity figure
//! (more spacing, an earlier return), never less margin; the station's occupancy and log use
//! the followed incarnation only.

use super::{PeerEntry, PeerTable, Reject, Suspicion};
use crate::ids::RobotId;
use crate::wire::Estimate;

/// Rival incarnations followed per robot id; a further one waits until one goes stale.
pub const MAX_RIVALS: usize = 2;

impl PeerTable {
    /// Follows `e`, refused as a conflicting incarnation of its robot id, as a rival stream.
    pub(super) fn offer_rival(&mut self, e: Estimate, now: f64) {
        let ours = self
            .own
            .as_ref()
            .is_some_and(|(r, i)| *r == e.robot && *i == e.incarnation);
        if ours || e.stamp > now + self.cfg.max_future || now - e.stamp > self.cfg.max_age {
            return;
        }
        let cfg = &self.cfg;
        let list = self.rivals.entry(e.robot.clone()).or_default();
        if let Some(stream) = list
            .iter_mut()
            .find(|s| s.estimate.incarnation == e.incarnation)
        {
            match stream.in_order(&e, now, cfg) {
                Ok(()) => {
                    let robot = e.robot.clone();
                    stream.accept(e, now, cfg, &mut self.suspected);
                    self.prefer_rival_in_good_standing(&robot, now);
                }
                Err(Reject::SeqConflict) => {
                    self.suspected[Suspicion::Contested.index()] += 1;
                    stream.convict(Suspicion::Contested, now, cfg.quarantine);
                }
                Err(_) => {}
            }
            return;
        }
        if list.len() >= MAX_RIVALS {
            // Room only by replacing the stalest stale stream.
            let stale = list
                .iter()
                .enumerate()
                .filter(|(_, s)| s.age(now) > cfg.max_age)
                .min_by(|a, b| a.1.received_at.total_cmp(&b.1.received_at))
                .map(|(i, _)| i);
            let Some(i) = stale else { return };
            list.swap_remove(i);
        }
        let robot = e.robot.clone();
        let mut stream = PeerEntry::new(e.clone(), now);
        stream.accept(e, now, cfg, &mut self.suspected);
        list.push(stream);
        self.prefer_rival_in_good_standing(&robot, now);
    }

    /// A quarantined followed stream gives way to a fresh rival in good standing: the rival is
    /// followed from now on (the station logs its arrivals), the other becomes the rival. An
    /// impostor that spoke first and lies loses the id to the robot that does not.
    fn prefer_rival_in_good_standing(&mut self, robot: &RobotId, now: f64) {
        let max_age = self.cfg.max_age;
        let Some(followed) = self.peers.get_mut(robot) else {
            return;
        };
        if followed.quarantine(now).is_none() {
            return;
        }
        let Some(list) = self.rivals.get_mut(robot) else {
            return;
        };
        let Some(good) = list.iter_mut().find(|s| s.fresh_and_free(now, max_age)) else {
            return;
        };
        std::mem::swap(followed, good);
        let (accepted, rival) = (followed.estimate.incarnation, good.estimate.incarnation);
        self.report_duplicate(robot, accepted, rival, now);
    }

    /// Drops the rival stream of `incarnation` (it became the followed one).
    pub(super) fn forget_rival(&mut self, robot: &RobotId, incarnation: u64) {
        if let Some(list) = self.rivals.get_mut(robot) {
            list.retain(|s| s.estimate.incarnation != incarnation);
            if list.is_empty() {
                self.rivals.remove(robot);
            }
        }
    }

    /// Rival streams of `robot` (for status and tests).
    pub fn rivals(&self, robot: &RobotId) -> &[PeerEntry] {
        self.rivals.get(robot).map_or(&[], Vec::as_slice)
    }

    /// How many rival streams of `robot` are in the view at `now`.
    pub fn rivals_in_view(&self, robot: &RobotId, now: f64) -> usize {
        self.rivals(robot)
            .iter()
            .filter(|s| self.in_view(robot, s, now))
            .count()
    }

    /// Forgets rival streams silent for `forget_after` s, and those of robots no longer known.
    pub(super) fn prune_rivals(&mut self, now: f64, forget_after: f64) {
        let peers = &self.peers;
        let own = self.own.as_ref().map(|(r, _)| r);
        self.rivals.retain(|robot, list| {
            list.retain(|s| s.age(now) <= forget_after);
            !list.is_empty() && (peers.contains_key(robot) || own == Some(robot))
        });
    }
}
