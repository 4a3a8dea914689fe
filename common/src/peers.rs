//! The peer table: what a robot knows about its fleet (SPEC §5.3, §5.4).
//!
//! Pure: no clock, no I/O. The daemon feeds it decoded (or raw) estimates and liveliness
//! events with the fleet time `now` (s), and asks it for the [`PeerView`] slice of the next
//! agent step.
//!
//! Rules:
//! * **Ordering.** Within one incarnation `seq` must increase: an equal `seq` is a
//!   [`Reject::DuplicateSeq`], a lower one [`Reject::OutOfOrder`].
//! * **Restarts.** A new incarnation of a known robot is a restart, accepted only if the robot's
//!   liveliness token went down since its last accepted estimate (the old process is gone) or
//!   its last estimate is stale. Otherwise it is a [`Reject::IncarnationConflict`] and recorded
//!   as a [`DuplicateReport`]: two processes claim the same robot id (the usual cause is a
//!   mis-configured second robot; an impostor looks the same).
//! * **Our own id.** An estimate claiming our robot id from another process is
//!   [`Reject::OwnRobotId`] and a duplicate report for ourselves.
//! * **Time.** An estimate stamped more than `max_age` ago is refused on arrival
//!   ([`Reject::TooOld`]) and leaves the view once it ages past `max_age`; one stamped more than
//!   `max_future` ahead of `now` is refused ([`Reject::FromFuture`]). Peers' `T_a` are aged on
//!   use: `T_a(now) = T_a − (now − stamp)`.
//! * **Membership.** With `require_liveliness` a peer is in the view only while its liveliness
//!   token is up; a token going down removes it at once.

use std::collections::{BTreeMap, BTreeSet};

use crate::agent::PeerView;
use crate::ids::RobotId;
use crate::wire::{self, Estimate, Phase, WireError};

/// Why an estimate was refused. [`Reject::as_str`] is the counter name in the status feed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Reject {
    /// Not a postcard estimate (truncated, garbage, bad varint, bad UTF-8, ...).
    Malformed,
    /// Another schema version.
    Version,
    /// A complete estimate followed by extra bytes.
    TrailingBytes,
    /// A NaN or infinite number.
    NonFinite,
    /// A finite but impossible value (negative voltage, discharge model out of range, ...).
    Invalid,
    /// The robot id is not a valid id.
    BadId,
    /// The robot id in the payload differs from the `<robot>` chunk of the key.
    KeyMismatch,
    /// Another process claims our own robot id.
    OwnRobotId,
    /// The robot is not in the configured list of fleet members.
    UnknownRobot,
    /// Same incarnation and sequence number as the last accepted estimate (a replay).
    DuplicateSeq,
    /// Same incarnation, lower sequence number.
    OutOfOrder,
    /// A second incarnation of a live robot: a duplicate robot id.
    IncarnationConflict,
    /// Stamped too far in the future.
    FromFuture,
    /// Already older than the staleness age when it arrived.
    TooOld,
}

impl Reject {
    /// Every reason, in counter order.
    pub const ALL: [Reject; 14] = [
        Reject::Malformed,
        Reject::Version,
        Reject::TrailingBytes,
        Reject::NonFinite,
        Reject::Invalid,
        Reject::BadId,
        Reject::KeyMismatch,
        Reject::OwnRobotId,
        Reject::UnknownRobot,
        Reject::DuplicateSeq,
        Reject::OutOfOrder,
        Reject::IncarnationConflict,
        Reject::FromFuture,
        Reject::TooOld,
    ];

    /// The snake_case counter name.
    pub fn as_str(self) -> &'static str {
        match self {
            Reject::Malformed => "malformed",
            Reject::Version => "version",
            Reject::TrailingBytes => "trailing_bytes",
            Reject::NonFinite => "non_finite",
            Reject::Invalid => "invalid",
            Reject::BadId => "bad_id",
            Reject::KeyMismatch => "key_mismatch",
            Reject::OwnRobotId => "own_robot_id",
            Reject::UnknownRobot => "unknown_robot",
            Reject::DuplicateSeq => "duplicate_seq",
            Reject::OutOfOrder => "out_of_order",
            Reject::IncarnationConflict => "incarnation_conflict",
            Reject::FromFuture => "from_future",
            Reject::TooOld => "too_old",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

impl std::fmt::Display for Reject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl From<&WireError> for Reject {
    fn from(e: &WireError) -> Self {
        match e {
            WireError::Version { .. } => Reject::Version,
            WireError::TrailingBytes { .. } => Reject::TrailingBytes,
            WireError::Malformed(_) => Reject::Malformed,
            WireError::NonFinite { .. } => Reject::NonFinite,
            WireError::Invalid { .. } => Reject::Invalid,
            WireError::Id(_) => Reject::BadId,
        }
    }
}

/// Settings of the table. Times on the fleet clock, seconds.
#[derive(Debug, Clone, PartialEq)]
pub struct PeerTableConfig {
    /// s, an estimate older than this (`now − stamp`) is stale: it leaves the view, and a new
    /// incarnation of its robot is accepted as a restart. > 0.
    pub max_age: f64,
    /// s, an estimate stamped more than this ahead of `now` is refused. ≥ 0.
    pub max_future: f64,
    /// Peers are in the view only while their liveliness token is up.
    pub require_liveliness: bool,
    /// If set, only these robots are accepted ([`Reject::UnknownRobot`] otherwise).
    pub members: Option<BTreeSet<RobotId>>,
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

/// Two processes claim one robot id.
#[derive(Debug, Clone, PartialEq)]
pub struct DuplicateReport {
    /// The incarnation the table follows (ours, for [`Reject::OwnRobotId`]).
    pub accepted_incarnation: u64,
    /// The other incarnation seen most recently.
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
}

impl PeerEntry {
    /// s, age of the last estimate at `now`.
    pub fn age(&self, now: f64) -> f64 {
        now - self.estimate.stamp
    }
}

/// The table. See the [module docs](self).
#[derive(Debug, Clone)]
pub struct PeerTable {
    own: RobotId,
    own_incarnation: u64,
    cfg: PeerTableConfig,
    peers: BTreeMap<RobotId, PeerEntry>,
    alive: BTreeMap<RobotId, bool>,
    duplicates: BTreeMap<RobotId, DuplicateReport>,
    rejected: [u64; Reject::ALL.len()],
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
}

impl PeerTable {
    /// An empty table for robot `own` running as `own_incarnation`.
    pub fn new(own: RobotId, own_incarnation: u64, cfg: PeerTableConfig) -> Self {
        Self {
            own,
            own_incarnation,
            cfg,
            peers: BTreeMap::new(),
            alive: BTreeMap::new(),
            duplicates: BTreeMap::new(),
            rejected: [0; Reject::ALL.len()],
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

    /// Robots claimed by two processes (ourselves included).
    pub fn duplicates(&self) -> &BTreeMap<RobotId, DuplicateReport> {
        &self.duplicates
    }

    /// The entry of `robot`.
    pub fn get(&self, robot: &RobotId) -> Option<&PeerEntry> {
        self.peers.get(robot)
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

    /// Offers a validated estimate received at fleet time `now`.
    pub fn offer(&mut self, e: Estimate, now: f64) -> Result<Accepted, Reject> {
        let r = self.check(&e, now);
        match r {
            Ok(kind) => {
                let robot = e.robot.clone();
                let entry = self.peers.entry(robot).or_insert_with(|| PeerEntry {
                    estimate: e.clone(),
                    received_at: now,
                    accepted: 0,
                    restarts: 0,
                    down_since_accept: false,
                });
                entry.estimate = e;
                entry.received_at = now;
                entry.accepted += 1;
                entry.down_since_accept = false;
                if matches!(kind, Accepted::Restart { .. }) {
                    entry.restarts += 1;
                }
                Ok(kind)
            }
            Err(reason) => {
                self.count(reason);
                Err(reason)
            }
        }
    }

    fn check(&mut self, e: &Estimate, now: f64) -> Result<Accepted, Reject> {
        if e.robot == self.own {
            let d = self
                .duplicates
                .entry(e.robot.clone())
                .or_insert(DuplicateReport {
                    accepted_incarnation: self.own_incarnation,
                    rival_incarnation: e.incarnation,
                    rejected: 0,
                    last_seen: now,
                });
            d.rival_incarnation = e.incarnation;
            d.rejected += 1;
            d.last_seen = now;
            return Err(Reject::OwnRobotId);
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
            return Ok(Accepted::New);
        };
        let last = &entry.estimate;
        if e.incarnation == last.incarnation {
            return match e.seq.cmp(&last.seq) {
                std::cmp::Ordering::Greater => Ok(Accepted::Update),
                std::cmp::Ordering::Equal => Err(Reject::DuplicateSeq),
                std::cmp::Ordering::Less => Err(Reject::OutOfOrder),
            };
        }
        let stale = entry.age(now) > self.cfg.max_age;
        if stale || entry.down_since_accept {
            return Ok(Accepted::Restart {
                previous: last.incarnation,
            });
        }
        let accepted_incarnation = last.incarnation;
        let d = self
            .duplicates
            .entry(e.robot.clone())
            .or_insert(DuplicateReport {
                accepted_incarnation,
                rival_incarnation: e.incarnation,
                rejected: 0,
                last_seen: now,
            });
        d.accepted_incarnation = accepted_incarnation;
        d.rival_incarnation = e.incarnation;
        d.rejected += 1;
        d.last_seen = now;
        Err(Reject::IncarnationConflict)
    }

    /// A liveliness change of `robot` (token up or down).
    pub fn liveliness(&mut self, robot: &RobotId, up: bool) {
        if robot == &self.own {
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
        match self.alive.get(robot) {
            Some(up) => *up,
            None => !self.cfg.require_liveliness,
        }
    }

    fn in_view(&self, robot: &RobotId, entry: &PeerEntry, now: f64) -> bool {
        self.is_alive(robot) && entry.age(now) <= self.cfg.max_age
    }

    /// Fills `out` with the peers of the next step: live, fresh, `T_a` aged to `now`.
    pub fn view<'a>(&'a self, now: f64, out: &mut Vec<PeerView<'a>>) {
        out.clear();
        for (robot, entry) in &self.peers {
            if self.in_view(robot, entry, now) {
                out.push(PeerView {
                    id: robot.as_str(),
                    t_a: entry.estimate.t_a_at(now),
                    phase: entry.estimate.phase,
                });
            }
        }
    }

    /// How many peers are in the view at `now`.
    pub fn view_len(&self, now: f64) -> usize {
        self.peers
            .iter()
            .filter(|(r, e)| self.in_view(r, e, now))
            .count()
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
                }
            })
            .collect()
    }

    /// Forgets peers whose token is down and whose estimate is older than `forget_after` s, and
    /// duplicate reports not refreshed for as long; bounds the table's memory.
    pub fn prune(&mut self, now: f64, forget_after: f64) {
        let alive = &self.alive;
        self.peers.retain(|robot, e| {
            alive.get(robot).copied().unwrap_or(true) || e.age(now) <= forget_after
        });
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{Discharge, ESTIMATE_SCHEMA_VERSION};

    fn id(s: &str) -> RobotId {
        RobotId::new(s).expect("valid id")
    }

    fn est(robot: &str, inc: u64, seq: u64, stamp: f64, t_a: f64) -> Estimate {
        Estimate {
            robot: id(robot),
            seq,
            incarnation: inc,
            stamp,
            position: [1.0, 2.0],
            voltage: 7.9,
            v_m: 7.4,
            t_a,
            phase: Phase::Mission,
            discharge: Discharge {
                v0: 8.1,
                k_b: 1.1911,
                k_e: 0.0012,
                v_lb: 7.2,
            },
        }
    }

    fn table() -> PeerTable {
        PeerTable::new(
            id("me"),
            99,
            PeerTableConfig {
                max_age: 2.0,
                max_future: 0.5,
                require_liveliness: true,
                members: None,
            },
        )
    }

    fn view(t: &PeerTable, now: f64) -> Vec<(String, f64)> {
        let mut out = Vec::new();
        t.view(now, &mut out);
        out.iter().map(|p| (p.id.to_owned(), p.t_a)).collect()
    }

    #[test]
    fn ages_t_a_with_the_controlled_clock() {
        let mut t = table();
        t.liveliness(&id("a"), true);
        assert_eq!(
            t.offer(est("a", 1, 0, 10.0, 300.0), 10.1),
            Ok(Accepted::New)
        );
        assert_eq!(view(&t, 10.5), vec![("a".into(), 299.5)]);
        assert_eq!(view(&t, 11.75), vec![("a".into(), 298.25)]);
        // Older than max_age: leaves the view, stays in the table.
        assert!(view(&t, 12.01).is_empty());
        assert!(t.get(&id("a")).is_some());
    }

    #[test]
    fn ordering_within_an_incarnation() {
        let mut t = table();
        t.liveliness(&id("a"), true);
        assert!(t.offer(est("a", 1, 5, 10.0, 300.0), 10.0).is_ok());
        assert_eq!(
            t.offer(est("a", 1, 5, 10.1, 300.0), 10.1),
            Err(Reject::DuplicateSeq)
        );
        assert_eq!(
            t.offer(est("a", 1, 4, 10.2, 300.0), 10.2),
            Err(Reject::OutOfOrder)
        );
        assert_eq!(
            t.offer(est("a", 1, 6, 10.3, 299.0), 10.3),
            Ok(Accepted::Update)
        );
        assert_eq!(t.rejected_count(Reject::DuplicateSeq), 1);
        assert_eq!(t.rejected_count(Reject::OutOfOrder), 1);
        // State intact: the last accepted is seq 6.
        assert_eq!(t.get(&id("a")).map(|e| e.estimate.seq), Some(6));
    }

    #[test]
    fn restart_needs_liveliness_flap_or_staleness() {
        let mut t = table();
        t.liveliness(&id("a"), true);
        assert!(t.offer(est("a", 1, 100, 10.0, 300.0), 10.0).is_ok());
        // A second live incarnation: conflict, reported as a duplicate id.
        assert_eq!(
            t.offer(est("a", 2, 0, 10.1, 300.0), 10.1),
            Err(Reject::IncarnationConflict)
        );
        let d = t.duplicates().get(&id("a")).expect("reported");
        assert_eq!((d.accepted_incarnation, d.rival_incarnation), (1, 2));
        // Alternating: the old one keeps going, the rival keeps being refused.
        assert!(t.offer(est("a", 1, 101, 10.2, 300.0), 10.2).is_ok());
        assert!(t.offer(est("a", 2, 1, 10.3, 300.0), 10.3).is_err());
        assert_eq!(t.duplicates()[&id("a")].rejected, 2);
        // The token goes down and up: the new incarnation is a restart.
        t.liveliness(&id("a"), false);
        assert!(view(&t, 10.4).is_empty(), "down leaves the view at once");
        t.liveliness(&id("a"), true);
        assert_eq!(
            t.offer(est("a", 2, 2, 10.5, 300.0), 10.5),
            Ok(Accepted::Restart { previous: 1 })
        );
        assert_eq!(t.get(&id("a")).map(|e| e.restarts), Some(1));
        // The old incarnation is now the rival.
        assert_eq!(
            t.offer(est("a", 1, 102, 10.6, 300.0), 10.6),
            Err(Reject::IncarnationConflict)
        );
    }

    #[test]
    fn restart_after_staleness() {
        let mut t = table();
        t.liveliness(&id("a"), true);
        assert!(t.offer(est("a", 1, 100, 10.0, 300.0), 10.0).is_ok());
        assert_eq!(
            t.offer(est("a", 7, 0, 12.5, 300.0), 12.5),
            Ok(Accepted::Restart { previous: 1 })
        );
    }

    #[test]
    fn own_id_future_old_and_unknown_are_refused() {
        let mut t = table();
        assert_eq!(
            t.offer(est("me", 5, 0, 10.0, 300.0), 10.0),
            Err(Reject::OwnRobotId)
        );
        assert_eq!(t.duplicates()[&id("me")].accepted_incarnation, 99);
        assert_eq!(
            t.offer(est("a", 1, 0, 11.0, 300.0), 10.0),
            Err(Reject::FromFuture)
        );
        assert_eq!(
            t.offer(est("a", 1, 0, 7.0, 300.0), 10.0),
            Err(Reject::TooOld)
        );
        let mut t = PeerTable::new(
            id("me"),
            1,
            PeerTableConfig {
                members: Some([id("a")].into_iter().collect()),
                ..table().cfg
            },
        );
        assert_eq!(
            t.offer(est("b", 1, 0, 10.0, 300.0), 10.0),
            Err(Reject::UnknownRobot)
        );
        assert!(t.offer(est("a", 1, 0, 10.0, 300.0), 10.0).is_ok());
    }

    #[test]
    fn bytes_are_decoded_strictly_and_counted() {
        let mut t = table();
        let a = id("a");
        let good = wire::encode(&est("a", 1, 0, 10.0, 300.0));
        assert_eq!(t.offer_bytes(&a, &good, 10.0), Ok(Accepted::New));
        assert_eq!(
            t.offer_bytes(&id("b"), &wire::encode(&est("a", 1, 1, 10.0, 1.0)), 10.0)
                .map_err(|e| e.0),
            Err(Reject::KeyMismatch)
        );
        assert_eq!(
            t.offer_bytes(&a, &[0xff, 0xff, 0xff, 0xff, 0xff], 10.0)
                .map_err(|e| e.0),
            Err(Reject::Malformed)
        );
        let mut wrong = good.clone();
        wrong[0] = (ESTIMATE_SCHEMA_VERSION + 1) as u8;
        assert_eq!(
            t.offer_bytes(&a, &wrong, 10.0).map_err(|e| e.0),
            Err(Reject::Version)
        );
        let mut nan = est("a", 1, 2, 10.0, 300.0);
        nan.voltage = f64::NAN;
        assert_eq!(
            t.offer_bytes(&a, &wire::encode(&nan), 10.0)
                .map_err(|e| e.0),
            Err(Reject::NonFinite)
        );
        let mut trailing = wire::encode(&est("a", 1, 3, 10.0, 300.0));
        trailing.push(0);
        assert_eq!(
            t.offer_bytes(&a, &trailing, 10.0).map_err(|e| e.0),
            Err(Reject::TrailingBytes)
        );
        let counts: BTreeMap<&str, u64> = t.rejected().map(|(r, n)| (r.as_str(), n)).collect();
        assert_eq!(counts["malformed"], 1);
        assert_eq!(counts["version"], 1);
        assert_eq!(counts["non_finite"], 1);
        assert_eq!(counts["key_mismatch"], 1);
        assert_eq!(t.get(&a).map(|e| e.estimate.seq), Some(0), "state intact");
    }

    #[test]
    fn membership_and_prune() {
        let mut t = table();
        assert!(t.offer(est("a", 1, 0, 10.0, 300.0), 10.0).is_ok());
        assert!(view(&t, 10.0).is_empty(), "no token yet");
        t.liveliness(&id("a"), true);
        t.liveliness(&id("b"), true);
        assert_eq!(view(&t, 10.0).len(), 1);
        assert_eq!(t.summary(10.0).len(), 2, "b known by its token only");
        t.liveliness(&id("a"), false);
        assert_eq!(t.view_len(10.0), 0);
        t.prune(20.0, 5.0);
        assert!(t.get(&id("a")).is_none());
        assert_eq!(t.summary(20.0).len(), 1);
        let relaxed = PeerTable::new(
            id("me"),
            1,
            PeerTableConfig {
                require_liveliness: false,
                ..table().cfg
            },
        );
        let mut relaxed = relaxed;
        assert!(relaxed.offer(est("a", 1, 0, 10.0, 300.0), 10.0).is_ok());
        assert_eq!(relaxed.view_len(10.0), 1);
    }
}
