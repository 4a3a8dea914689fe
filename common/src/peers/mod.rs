//! The peer table: what a robot knows about its fleet (docs/energy-guarantee.md, "Peers are evidence").
//!
//! Pure: no clock, no I/O. The daemon feeds it decoded (or raw) estimates and liveliness
//! events with the fleet time `now` (s), and asks it for the [`PeerView`] slice of the next
//! agent step.
//!
//! Peers are evidence, not orders: an estimate is refused if it cannot belong to the stream
//! the table follows, and a peer whose accepted estimates contradict themselves is
//! quarantined (kept in the table and the status, out of the view).
//!
//! Rules:
//! * **Ordering.** Within one incarnation `seq` must increase and `stamp` must not decrease: a
//!   lower `seq` or an earlier stamp is [`Reject::OutOfOrder`]; an equal `seq` with equal
//!   content is a replay, [`Reject::DuplicateSeq`]; an equal `seq` with other content is a
//!   [`Reject::SeqConflict`] (two sources speak as one incarnation): a [`DuplicateReport`], and
//!   the robot is quarantined as [`Suspicion::Contested`].
//! * **Sequence jumps.** `seq` may run ahead of the last accepted one by at most
//!   `seq_slack + max_seq_rate × (now − received_at)` ([`Reject::SeqJump`] otherwise): receiver
//!   time, since a peer's stamps freeze while its telemetry is lost. A hijacker announcing a
//!   huge `seq` cannot lock the real robot out.
//! * **Restarts.** A new incarnation of a known robot is a restart, accepted only if the robot's
//!   liveliness token went down since its last accepted estimate (the old process is gone) or
//!   its last estimate is stale. Otherwise it is a [`Reject::IncarnationConflict`] and recorded
//!   as a [`DuplicateReport`]: two processes claim the same robot id (the usual cause is a
//!   mis-configured second robot; an impostor looks the same). A restart lifts a quarantine
//!   and clears the plausibility history; the offence count stays.
//! * **Our own id.** An estimate claiming our robot id from another process is
//!   [`Reject::OwnRobotId`] and a duplicate report for ourselves.
//! * **Rivals.** A refused second incarnation (of a peer's id or ours) is still a robot until
//!   shown otherwise: it is followed as a *rival* stream under the same ordering, time and
//!   plausibility rules, and while fresh and free it is in the view beside the followed one
//!   ([`rivals`]). A quarantined followed stream gives way to a rival in good standing.
//!   Whoever speaks first under an id, the other cannot make the fleet blind to a robot.
//! * **Time.** An estimate stamped more than `max_age` ago is refused on arrival
//!   ([`Reject::TooOld`]) and leaves the view once it ages past `max_age`; one stamped more than
//!   `max_future` ahead of `now` is refused ([`Reject::FromFuture`]). Peers' `T_a` are aged on
//!   use: `T_a(now) = T_a − (now − stamp)`.
//! * **Model.** The table follows one battery model ([`PeerTableConfig::model`]); an estimate
//!   of the other is [`Reject::OtherModel`], never stored.
//! * **Departed arrivals.** With [`PeerTableConfig::keep_arrival`] (chapter 4), a peer that
//!   has left the station still shows its arrival (`Charging`, `t_a = t_arrived − now`) in the
//!   view until `keep_arrival` after it.
//! * **Membership.** With `require_liveliness` a peer is in the view only while its liveliness
//!   token is up; a token going down removes it at once.
//! * **Plausibility.** Every accepted estimate is stored, then judged
//!   ([`plausibility`]): `t_a` must be the arrival time (5.20) of its own voltage, `V_m` and
//!   discharge ([`Suspicion::InconsistentArrival`]); `V_m ≥ V_lb`
//!   ([`Suspicion::VmBelowFloor`]); away from the station the voltage must run down at least
//!   `min_discharge_ratio` of model time per `check_window` of stamps
//!   ([`Suspicion::NotDischarging`]); a returning stretch may last at most
//!   `T_a,full + overdue_slack` ([`Suspicion::Overdue`]); on its mission, a peer must be able to
//!   reach the station within its `T_a` at the fleet's top speed ([`Suspicion::Unreachable`]).
//! * **Bounds.** The table holds at most `max_robots` robots with estimates, and as many
//!   liveliness tokens: a new robot beyond that displaces the longest-silent stale robot
//!   without a token, or is refused ([`Reject::TableFull`]); a token beyond it, or of a robot
//!   outside `members`, is not recorded (counted in [`PeerTable::liveliness_refused`]).
//!   [`PeerTable::prune`] forgets robots silent for long whose token is not up, including
//!   robots never seen alive.
//! * **Quarantine.** A verdict keeps the peer out of the view for
//!   `quarantine × 2^(offences − 1)` (at most 16 × `quarantine`) from the verdict; a verdict
//!   during a quarantine extends it without counting a new offence. A quarantined peer's
//!   estimates are still accepted and judged.

mod config;
mod fleet;
pub mod plausibility;
mod reject;
mod rivals;
#[cfg(test)]
mod tests;

use std::collections::{BTreeMap, BTreeSet};

pub use config::{PeerSite, PeerTableConfig, DEFAULT_MAX_ROBOTS};
pub use fleet::FleetCapacity;
pub use plausibility::{Quarantine, Suspicion};
pub use reject::Reject;
pub use rivals::MAX_RIVALS;

use crate::agent::PeerView;
use crate::ids::RobotId;
use crate::wire::{self, Estimate, Phase};
use plausibility::{at_station, Tracking};

/// Whether `seq` runs further ahead of `last_seq` than a sender could have counted in
/// `elapsed` fleet seconds since `last_seq` arrived: `slack` estimates at once, then
/// `max_rate` per fleet second (the receiver's clock: stamps freeze while a sender's telemetry
/// is lost). A hijacker announcing a `seq` near 2⁶⁴ cannot lock the real stream out.
pub fn seq_jump(last_seq: u64, seq: u64, elapsed: f64, slack: u64, max_rate: f64) -> bool {
    let beyond_slack = seq.saturating_sub(last_seq).saturating_sub(slack);
    // u64 → f64 rounds, but only far beyond any honest rate.
    beyond_slack > 0 && beyond_slack as f64 > max_rate * elapsed.max(0.0)
}

/// What an accepted estimate was.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accepted {
    /// The first estimate of this robot.
    New,
    /// The next estimate of a known incarnation.
    Update,
    /// A new incarnation replacing `previous` (the robot's process restarted).
    Restart {
        /// The incarnation it replaced.
        previous: u64,
    },
}

/// Two processes claim one robot id (or one incarnation, for [`Reject::SeqConflict`]).
#[derive(Debug, Clone, PartialEq)]
pub struct DuplicateReport {
    /// The incarnation the table follows (ours, for [`Reject::OwnRobotId`]).
    pub accepted_incarnation: u64,
    /// The other incarnation seen most recently (the followed one itself after a
    /// [`Reject::SeqConflict`]).
    pub rival_incarnation: u64,
    /// How many rival estimates were refused.
    pub rejected: u64,
    /// s, fleet time of the last rival estimate.
    pub last_seen: f64,
}

/// One known peer.
#[derive(Debug, Clone, PartialEq)]
pub struct PeerEntry {
    /// The last accepted estimate.
    pub estimate: Estimate,
    /// s, fleet time at which it was accepted.
    pub received_at: f64,
    /// Estimates accepted from this robot (all incarnations).
    pub accepted: u64,
    /// Restarts seen.
    pub restarts: u64,
    /// The liveliness token went down since the last accepted estimate.
    down_since_accept: bool,
    /// History of the current incarnation for the plausibility checks.
    tracking: Tracking,
    /// The last quarantine, in force or not.
    quarantine: Option<Quarantine>,
    /// Verdicts that opened a quarantine, all incarnations.
    offences: u32,
    /// s, fleet time of the robot's arrival at the station, while it charges: the stamp of
    /// its first charging estimate seen at the station (never earlier than the arrival).
    arrived: Option<f64>,
    /// s, the arrival of its last stay once it has left (for [`PeerTableConfig::keep_arrival`]).
    departed: Option<f64>,
}

impl PeerEntry {
    fn new(estimate: Estimate, now: f64) -> Self {
        Self {
            estimate,
            received_at: now,
            accepted: 0,
            restarts: 0,
            down_since_accept: false,
            tracking: Tracking::default(),
            quarantine: None,
            offences: 0,
            arrived: None,
            departed: None,
        }
    }

    /// Stores the next accepted estimate of this stream, then judges it; a verdict is
    /// counted in `suspected` and quarantines the stream.
    fn accept(&mut self, e: Estimate, now: f64, cfg: &PeerTableConfig, suspected: &mut [u64]) {
        let was_charging = self.accepted > 0 && self.estimate.phase == Phase::Charging;
        let before = self.arrived;
        self.arrived = match (e.phase, self.arrived) {
            (Phase::Charging, Some(at)) if was_charging => Some(at),
            (Phase::Charging, _) => at_station(&e, cfg).then_some(e.stamp),
            _ => None,
        };
        if self.arrived.is_some() {
            self.departed = None;
        } else if before.is_some() {
            self.departed = before;
        }
        self.estimate = e;
        self.received_at = now;
        self.accepted += 1;
        self.down_since_accept = false;
        for reason in plausibility::judge(&self.estimate, &mut self.tracking, cfg) {
            suspected[reason.index()] += 1;
            self.convict(reason, now, cfg.quarantine);
        }
    }

    /// Whether `e` can follow this stream's last estimate (same incarnation): a higher `seq`,
    /// a stamp not earlier, and no more `seq` ahead than the sender could have counted.
    fn in_order(&self, e: &Estimate, now: f64, cfg: &PeerTableConfig) -> Result<(), Reject> {
        let last = &self.estimate;
        match e.seq.cmp(&last.seq) {
            std::cmp::Ordering::Less => Err(Reject::OutOfOrder),
            std::cmp::Ordering::Greater if e.stamp < last.stamp => Err(Reject::OutOfOrder),
            std::cmp::Ordering::Greater => {
                let elapsed = now - self.received_at;
                if seq_jump(last.seq, e.seq, elapsed, cfg.seq_slack, cfg.max_seq_rate) {
                    Err(Reject::SeqJump)
                } else {
                    Ok(())
                }
            }
            std::cmp::Ordering::Equal if e == last => Err(Reject::DuplicateSeq),
            std::cmp::Ordering::Equal => Err(Reject::SeqConflict),
        }
    }

    /// Whether the stream is in a view at `now`: fresh and not quarantined (liveliness is
    /// the table's to judge).
    fn fresh_and_free(&self, now: f64, max_age: f64) -> bool {
        self.age(now) <= max_age && self.quarantine(now).is_none()
    }

    /// s, age of the last estimate at `now`.
    pub fn age(&self, now: f64) -> f64 {
        now - self.estimate.stamp
    }

    /// The quarantine in force at `now`, if any.
    pub fn quarantine(&self, now: f64) -> Option<&Quarantine> {
        self.quarantine.as_ref().filter(|q| q.is_active(now))
    }

    /// Offences so far (quarantines opened), kept across restarts.
    pub fn offences(&self) -> u32 {
        self.offences
    }

    /// Applies a verdict at `now`: extends a quarantine in force, or opens the next offence.
    fn convict(&mut self, reason: Suspicion, now: f64, base: f64) {
        if let Some(q) = self.quarantine.as_mut().filter(|q| q.is_active(now)) {
            let until = now + plausibility::quarantine_length(base, q.offences);
            q.until = q.until.max(until);
            return;
        }
        self.offences = self.offences.saturating_add(1);
        self.quarantine = Some(Quarantine {
            reason,
            since: now,
            until: now + plausibility::quarantine_length(base, self.offences),
            offences: self.offences,
        });
    }
}

/// The table. See the [module docs](self).
#[derive(Debug, Clone)]
pub struct PeerTable {
    /// Our robot and incarnation; `None` for an observer (the station).
    own: Option<(RobotId, u64)>,
    cfg: PeerTableConfig,
    peers: BTreeMap<RobotId, PeerEntry>,
    /// Other live incarnations of a robot id (ours included): see [`rivals`].
    rivals: BTreeMap<RobotId, Vec<PeerEntry>>,
    alive: BTreeMap<RobotId, bool>,
    duplicates: BTreeMap<RobotId, DuplicateReport>,
    rejected: [u64; Reject::ALL.len()],
    suspected: [u64; Suspicion::ALL.len()],
    liveliness_refused: u64,
}

/// A summary line per peer, for status feeds.
#[derive(Debug, Clone, PartialEq)]
pub struct PeerSummary<'a> {
    /// The robot.
    pub robot: &'a RobotId,
    /// Its entry, if an estimate was accepted.
    pub entry: Option<&'a PeerEntry>,
    /// Liveliness token state, if one was ever seen.
    pub alive: Option<bool>,
    /// In the step's view now.
    pub in_view: bool,
    /// The quarantine in force now, if any.
    pub quarantine: Option<Quarantine>,
}

impl PeerTable {
    /// An empty table for robot `own` running as `own_incarnation`.
    pub fn new(own: RobotId, own_incarnation: u64, cfg: PeerTableConfig) -> Self {
        Self::with_owner(Some((own, own_incarnation)), cfg)
    }

    /// An empty table for an observer that is no robot (the station): every robot is a peer,
    /// under the same rules.
    pub fn observer(cfg: PeerTableConfig) -> Self {
        Self::with_owner(None, cfg)
    }

    fn with_owner(own: Option<(RobotId, u64)>, cfg: PeerTableConfig) -> Self {
        Self {
            own,
            cfg,
            peers: BTreeMap::new(),
            rivals: BTreeMap::new(),
            alive: BTreeMap::new(),
            duplicates: BTreeMap::new(),
            rejected: [0; Reject::ALL.len()],
            suspected: [0; Suspicion::ALL.len()],
            liveliness_refused: 0,
        }
    }

    /// The settings.
    pub fn config(&self) -> &PeerTableConfig {
        &self.cfg
    }

    /// Counts a refusal made outside the table (e.g. a key that is not an estimate key).
    pub fn count(&mut self, reason: Reject) {
        self.rejected[reason.index()] += 1;
    }

    /// Refusal counters, every reason (zeros included), in [`Reject::ALL`] order.
    pub fn rejected(&self) -> impl Iterator<Item = (Reject, u64)> + '_ {
        Reject::ALL.iter().map(|r| (*r, self.rejected[r.index()]))
    }

    /// The count for one reason.
    pub fn rejected_count(&self, reason: Reject) -> u64 {
        self.rejected[reason.index()]
    }

    /// Verdict counters, every reason (zeros included), in [`Suspicion::ALL`] order.
    pub fn suspicions(&self) -> impl Iterator<Item = (Suspicion, u64)> + '_ {
        Suspicion::ALL
            .iter()
            .map(|s| (*s, self.suspected[s.index()]))
    }

    /// The verdict count for one reason.
    pub fn suspicion_count(&self, reason: Suspicion) -> u64 {
        self.suspected[reason.index()]
    }

    /// Robots claimed by two processes (ourselves included).
    pub fn duplicates(&self) -> &BTreeMap<RobotId, DuplicateReport> {
        &self.duplicates
    }

    /// The entry of `robot`.
    pub fn get(&self, robot: &RobotId) -> Option<&PeerEntry> {
        self.peers.get(robot)
    }

    /// The quarantine of `robot` in force at `now`, if any.
    pub fn quarantine(&self, robot: &RobotId, now: f64) -> Option<&Quarantine> {
        self.peers.get(robot).and_then(|e| e.quarantine(now))
    }

    /// Decodes `bytes` received on the estimate key of `key_robot` and offers it to the table.
    pub fn offer_bytes(
        &mut self,
        key_robot: &RobotId,
        bytes: &[u8],
        now: f64,
    ) -> Result<Accepted, (Reject, String)> {
        let estimate = match wire::decode(bytes) {
            Ok(e) => e,
            Err(e) => {
                let r = Reject::from(&e);
                self.count(r);
                return Err((r, e.to_string()));
            }
        };
        if &estimate.robot != key_robot {
            self.count(Reject::KeyMismatch);
            return Err((
                Reject::KeyMismatch,
                format!(
                    "payload robot `{}` on the key of `{key_robot}`",
                    estimate.robot
                ),
            ));
        }
        self.offer(estimate, now)
            .map_err(|r| (r, "refused by the peer table".to_owned()))
    }

    /// Offers a validated estimate received at fleet time `now`. An accepted estimate is
    /// stored, then judged; a verdict quarantines its robot but does not refuse the estimate.
    pub fn offer(&mut self, e: Estimate, now: f64) -> Result<Accepted, Reject> {
        let kind = match self.check(&e, now) {
            Ok(kind) => kind,
            Err(reason) => {
                self.count(reason);
                if matches!(reason, Reject::OwnRobotId | Reject::IncarnationConflict) {
                    self.offer_rival(e, now);
                }
                return Err(reason);
            }
        };
        let robot = e.robot.clone();
        if matches!(kind, Accepted::Restart { .. }) {
            self.forget_rival(&robot, e.incarnation);
        }
        let entry = self
            .peers
            .entry(robot)
            .or_insert_with(|| PeerEntry::new(e.clone(), now));
        if matches!(kind, Accepted::Restart { .. }) {
            entry.restarts += 1;
            entry.tracking = Tracking::default();
            entry.quarantine = None;
        }
        entry.accept(e, now, &self.cfg, &mut self.suspected);
        Ok(kind)
    }

    fn check(&mut self, e: &Estimate, now: f64) -> Result<Accepted, Reject> {
        if e.discharge.kind() != self.cfg.model {
            return Err(Reject::OtherModel);
        }
        if let Some((own, own_incarnation)) = &self.own {
            if &e.robot == own {
                let accepted = *own_incarnation;
                self.report_duplicate(&e.robot, accepted, e.incarnation, now);
                return Err(Reject::OwnRobotId);
            }
        }
        if let Some(members) = &self.cfg.members {
            if !members.contains(&e.robot) {
                return Err(Reject::UnknownRobot);
            }
        }
        if e.stamp > now + self.cfg.max_future {
            return Err(Reject::FromFuture);
        }
        if now - e.stamp > self.cfg.max_age {
            return Err(Reject::TooOld);
        }
        let Some(entry) = self.peers.get(&e.robot) else {
            return self.make_room(now).map(|()| Accepted::New);
        };
        let last = &entry.estimate;
        if e.incarnation == last.incarnation {
            return self.check_same_incarnation(e, now);
        }
        let stale = entry.age(now) > self.cfg.max_age;
        if stale || entry.down_since_accept {
            return Ok(Accepted::Restart {
                previous: last.incarnation,
            });
        }
        let accepted = last.incarnation;
        self.report_duplicate(&e.robot, accepted, e.incarnation, now);
        Err(Reject::IncarnationConflict)
    }

    /// Room for one more robot: below `max_robots`, or after displacing the longest-silent
    /// robot whose estimate is stale and whose token is not up.
    fn make_room(&mut self, now: f64) -> Result<(), Reject> {
        if self.peers.len() < self.cfg.max_robots {
            return Ok(());
        }
        let max_age = self.cfg.max_age;
        let alive = &self.alive;
        let victim = self
            .peers
            .iter()
            .filter(|(r, e)| e.age(now) > max_age && alive.get(*r) != Some(&true))
            .min_by(|a, b| a.1.received_at.total_cmp(&b.1.received_at))
            .map(|(r, _)| r.clone());
        match victim {
            Some(r) => {
                self.peers.remove(&r);
                self.alive.remove(&r);
                Ok(())
            }
            None => Err(Reject::TableFull),
        }
    }

    /// Tokens refused (outside `members`, or no room): not recorded.
    pub fn liveliness_refused(&self) -> u64 {
        self.liveliness_refused
    }

    /// The next estimate of the followed incarnation: in order, not too far ahead, and the
    /// only one with its `seq`.
    fn check_same_incarnation(&mut self, e: &Estimate, now: f64) -> Result<Accepted, Reject> {
        let Some(entry) = self.peers.get_mut(&e.robot) else {
            return Ok(Accepted::New);
        };
        match entry.in_order(e, now, &self.cfg) {
            Ok(()) => Ok(Accepted::Update),
            Err(Reject::SeqConflict) => {
                self.suspected[Suspicion::Contested.index()] += 1;
                entry.convict(Suspicion::Contested, now, self.cfg.quarantine);
                let incarnation = e.incarnation;
                self.report_duplicate(&e.robot, incarnation, incarnation, now);
                Err(Reject::SeqConflict)
            }
            Err(r) => Err(r),
        }
    }

    fn report_duplicate(&mut self, robot: &RobotId, accepted: u64, rival: u64, now: f64) {
        let d = self
            .duplicates
            .entry(robot.clone())
            .or_insert(DuplicateReport {
                accepted_incarnation: accepted,
                rival_incarnation: rival,
                rejected: 0,
                last_seen: now,
            });
        d.accepted_incarnation = accepted;
        d.rival_incarnation = rival;
        d.rejected += 1;
        d.last_seen = now;
    }

    /// A liveliness change of `robot` (token up or down).
    pub fn liveliness(&mut self, robot: &RobotId, up: bool) {
        if self.own.as_ref().is_some_and(|(own, _)| own == robot) {
            return;
        }
        let member = self.cfg.members.as_ref().is_none_or(|m| m.contains(robot));
        let known = self.alive.contains_key(robot) || self.peers.contains_key(robot);
        if !member || (!known && (!up || self.alive.len() >= self.cfg.max_robots)) {
            // A token of no member, a vanishing token never recorded, or no room.
            if up {
                self.liveliness_refused += 1;
            }
            return;
        }
        self.alive.insert(robot.clone(), up);
        if !up {
            if let Some(e) = self.peers.get_mut(robot) {
                e.down_since_accept = true;
            }
        }
    }

    fn is_alive(&self, robot: &RobotId) -> bool {
        // A rival of our own id shares our token, which is up while we run.
        if self.own.as_ref().is_some_and(|(own, _)| own == robot) {
            return true;
        }
        match self.alive.get(robot) {
            Some(up) => *up,
            None => !self.cfg.require_liveliness,
        }
    }

    fn in_view(&self, robot: &RobotId, entry: &PeerEntry, now: f64) -> bool {
        self.is_alive(robot) && entry.fresh_and_free(now, self.cfg.max_age)
    }

    /// The streams in the view at `now`: every followed peer, then every rival incarnation
    /// (a duplicate id counts as two robots).
    fn peers_in_view(&self, now: f64) -> impl Iterator<Item = (&RobotId, &PeerEntry)> + '_ {
        let rivals = self
            .rivals
            .iter()
            .flat_map(|(robot, list)| list.iter().map(move |e| (robot, e)));
        self.peers
            .iter()
            .chain(rivals)
            .filter(move |(r, e)| self.in_view(r, e, now))
    }

    /// Fills `out` with the peers of the next step: live, fresh, not quarantined, `T_a` aged
    /// to `now`; rival incarnations of a robot id included.
    pub fn view<'a>(&'a self, now: f64, out: &mut Vec<PeerView<'a>>) {
        out.clear();
        let keep = self.cfg.keep_arrival;
        out.extend(self.peers_in_view(now).map(|(robot, entry)| {
            let departed = entry
                .departed
                .filter(|at| keep.is_some_and(|k| now - at < k));
            match (entry.arrived, departed) {
                (Some(at), _) => PeerView {
                    id: robot.as_str(),
                    t_a: at - now,
                    phase: entry.estimate.phase,
                },
                (None, Some(at)) => PeerView {
                    id: robot.as_str(),
                    t_a: at - now,
                    phase: Phase::Charging,
                },
                (None, None) => PeerView {
                    id: robot.as_str(),
                    t_a: entry.estimate.t_a_at(now),
                    phase: entry.estimate.phase,
                },
            }
        }));
    }

    /// How many streams are in the view at `now` (rival incarnations included).
    pub fn view_len(&self, now: f64) -> usize {
        self.peers_in_view(now).count()
    }

    /// Every robot the table knows of (estimate or token), for status feeds.
    pub fn summary(&self, now: f64) -> Vec<PeerSummary<'_>> {
        let mut robots: BTreeSet<&RobotId> = self.peers.keys().collect();
        robots.extend(self.alive.keys());
        robots
            .into_iter()
            .map(|robot| {
                let entry = self.peers.get(robot);
                PeerSummary {
                    robot,
                    entry,
                    alive: self.alive.get(robot).copied(),
                    in_view: entry.is_some_and(|e| self.in_view(robot, e, now)),
                    quarantine: entry.and_then(|e| e.quarantine(now)).copied(),
                }
            })
            .collect()
    }

    /// Forgets peers whose token is not up (down, or never seen) and whose estimate is older
    /// than `forget_after` s, and duplicate reports not refreshed for as long; bounds the
    /// table's memory.
    pub fn prune(&mut self, now: f64, forget_after: f64) {
        let alive = &self.alive;
        self.peers
            .retain(|robot, e| alive.get(robot) == Some(&true) || e.age(now) <= forget_after);
        self.prune_rivals(now, forget_after);
        let peers = &self.peers;
        self.alive
            .retain(|robot, up| *up || peers.contains_key(robot));
        self.duplicates
            .retain(|_, d| now - d.last_seen <= forget_after);
    }

    /// The phase of a peer in the view, if any (convenience for tests and status).
    pub fn phase_of(&self, robot: &RobotId) -> Option<Phase> {
        self.peers.get(robot).map(|e| e.estimate.phase)
    }
}
