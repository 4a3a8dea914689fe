//! Unit tests of the peer table; fixtures shared by the concept files below.

use super::*;
use crate::battery::ExponentialBattery;
use crate::wire::{Discharge, ESTIMATE_SCHEMA_VERSION};

mod arrivals;
mod bounds;
mod capacity;
mod honest;
mod models;
mod quarantine;
mod rivals;
mod sequence;
mod verdicts;

/// Table 5.1 of the thesis.
const TABLE_5_1: Discharge = crate::battery::TABLE_5_1;

/// Table 5.2 of the thesis: the faster discharge.
const TABLE_5_2: Discharge = crate::battery::TABLE_5_2;

/// The exponential parameters of an estimate of this table's model.
fn exp(e: &Estimate) -> Discharge {
    *e.discharge.exponential().expect("an exponential estimate")
}

fn exp_mut(e: &mut Estimate) -> &mut Discharge {
    e.discharge
        .exponential_mut()
        .expect("an exponential estimate")
}

fn id(s: &str) -> RobotId {
    RobotId::new(s).expect("valid id")
}

fn battery(d: &Discharge) -> ExponentialBattery {
    ExponentialBattery::new(d.v0, d.k_b, d.k_e).expect("valid model")
}

/// The `t_a` an honest agent reports: (5.20) of its own model.
fn consistent_t_a(d: &Discharge, voltage: f64, v_m: f64) -> f64 {
    battery(d).arrival_time(voltage, v_m)
}

/// A self-consistent mission estimate at 7.9 V, `V_m` 7.4 V, Table 5.1 discharge.
fn est(robot: &str, inc: u64, seq: u64, stamp: f64) -> Estimate {
    Estimate {
        robot: id(robot),
        seq,
        incarnation: inc,
        stamp,
        position: [1.0, 2.0],
        voltage: 7.9,
        v_m: 7.4,
        t_a: consistent_t_a(&TABLE_5_1, 7.9, 7.4),
        phase: Phase::Mission,
        discharge: TABLE_5_1.into(),
    }
}

fn config() -> PeerTableConfig {
    PeerTableConfig {
        max_age: 2.0,
        max_future: 0.5,
        ..PeerTableConfig::default()
    }
}

fn table() -> PeerTable {
    PeerTable::new(id("me"), 99, config())
}

/// A table that keeps peers fresh for long stretches of stamps, tokens not required.
fn patient_table() -> PeerTable {
    PeerTable::new(
        id("me"),
        99,
        PeerTableConfig {
            max_age: 1e6,
            require_liveliness: false,
            ..PeerTableConfig::default()
        },
    )
}

fn view(t: &PeerTable, now: f64) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    t.view(now, &mut out);
    out.iter().map(|p| (p.id.to_owned(), p.t_a)).collect()
}

/// An honest peer: publishes self-consistent estimates while its true voltage runs down
/// `true_rate` times as fast as its model says (up, linearly, while charging).
struct Honest {
    e: Estimate,
    v_true: f64,
    true_rate: f64,
    /// V/s while charging.
    charge_rate: f64,
}

impl Honest {
    fn new(robot: &str, d: Discharge, voltage: f64, v_m: f64) -> Self {
        let e = Estimate {
            robot: id(robot),
            seq: 0,
            incarnation: 1,
            stamp: 0.0,
            position: [0.0, 0.0],
            voltage,
            v_m,
            t_a: consistent_t_a(&d, voltage, v_m),
            phase: Phase::Mission,
            discharge: d.into(),
        };
        Self {
            e,
            v_true: voltage,
            true_rate: 1.0,
            charge_rate: 0.01,
        }
    }

    /// The estimate after `dt` s of measurement time in `phase`, the measurement off by
    /// `noise` V.
    fn step_noisy(&mut self, dt: f64, phase: Phase, noise: f64) -> Estimate {
        let d = exp(&self.e);
        self.v_true = match phase {
            Phase::Charging => (self.v_true + self.charge_rate * dt).min(d.v0),
            _ => {
                let real = ExponentialBattery::new(d.v0, d.k_b, d.k_e * self.true_rate);
                real.expect("valid model").discharge(self.v_true, dt)
            }
        };
        self.e.stamp += dt;
        self.e.seq += 1;
        self.e.phase = phase;
        self.e.voltage = self.v_true + noise;
        self.e.t_a = consistent_t_a(&d, self.e.voltage, self.e.v_m);
        self.e.clone()
    }

    fn step(&mut self, dt: f64, phase: Phase) -> Estimate {
        self.step_noisy(dt, phase, 0.0)
    }
}

/// Offers `e` received at its stamp; it must be accepted and its robot not quarantined.
fn feed_clean(t: &mut PeerTable, e: Estimate) {
    let (robot, now) = (e.robot.clone(), e.stamp);
    assert!(t.offer(e, now).is_ok(), "accepted at {now}");
    assert_eq!(t.quarantine(&robot, now), None, "at stamp {now}");
}

#[test]
fn ages_t_a_with_the_controlled_clock() {
    let mut t = table();
    t.liveliness(&id("a"), true);
    let t_a = consistent_t_a(&TABLE_5_1, 7.9, 7.4);
    assert_eq!(t.offer(est("a", 1, 0, 10.0), 10.1), Ok(Accepted::New));
    assert_eq!(view(&t, 10.5), vec![("a".into(), t_a - 0.5)]);
    assert_eq!(view(&t, 11.75), vec![("a".into(), t_a - 1.75)]);
    // Older than max_age: leaves the view, stays in the table.
    assert!(view(&t, 12.01).is_empty());
    assert!(t.get(&id("a")).is_some());
}

#[test]
fn ordering_within_an_incarnation() {
    let mut t = table();
    t.liveliness(&id("a"), true);
    assert!(t.offer(est("a", 1, 5, 10.0), 10.0).is_ok());
    assert_eq!(
        t.offer(est("a", 1, 5, 10.0), 10.1),
        Err(Reject::DuplicateSeq)
    );
    assert_eq!(t.offer(est("a", 1, 4, 10.2), 10.2), Err(Reject::OutOfOrder));
    assert_eq!(t.offer(est("a", 1, 6, 10.3), 10.3), Ok(Accepted::Update));
    assert_eq!(t.rejected_count(Reject::DuplicateSeq), 1);
    assert_eq!(t.rejected_count(Reject::OutOfOrder), 1);
    // State intact: the last accepted is seq 6; a replay is not a verdict.
    assert_eq!(t.get(&id("a")).map(|e| e.estimate.seq), Some(6));
    assert_eq!(t.quarantine(&id("a"), 10.3), None);
}

#[test]
fn restart_needs_liveliness_flap_or_staleness() {
    let mut t = table();
    t.liveliness(&id("a"), true);
    assert!(t.offer(est("a", 1, 100, 10.0), 10.0).is_ok());
    // A second live incarnation: conflict, reported as a duplicate id.
    assert_eq!(
        t.offer(est("a", 2, 0, 10.1), 10.1),
        Err(Reject::IncarnationConflict)
    );
    let d = t.duplicates().get(&id("a")).expect("reported");
    assert_eq!((d.accepted_incarnation, d.rival_incarnation), (1, 2));
    // Alternating: the old one keeps going, the rival keeps being refused.
    assert!(t.offer(est("a", 1, 101, 10.2), 10.2).is_ok());
    assert!(t.offer(est("a", 2, 1, 10.3), 10.3).is_err());
    assert_eq!(t.duplicates()[&id("a")].rejected, 2);
    // The token goes down and up: the new incarnation is a restart.
    t.liveliness(&id("a"), false);
    assert!(view(&t, 10.4).is_empty(), "down leaves the view at once");
    t.liveliness(&id("a"), true);
    assert_eq!(
        t.offer(est("a", 2, 2, 10.5), 10.5),
        Ok(Accepted::Restart { previous: 1 })
    );
    assert_eq!(t.get(&id("a")).map(|e| e.restarts), Some(1));
    // The old incarnation is now the rival.
    assert_eq!(
        t.offer(est("a", 1, 102, 10.6), 10.6),
        Err(Reject::IncarnationConflict)
    );
}

#[test]
fn restart_after_staleness() {
    let mut t = table();
    t.liveliness(&id("a"), true);
    assert!(t.offer(est("a", 1, 100, 10.0), 10.0).is_ok());
    assert_eq!(
        t.offer(est("a", 7, 0, 12.5), 12.5),
        Ok(Accepted::Restart { previous: 1 })
    );
}

#[test]
fn own_id_future_old_and_unknown_are_refused() {
    let mut t = table();
    assert_eq!(
        t.offer(est("me", 5, 0, 10.0), 10.0),
        Err(Reject::OwnRobotId)
    );
    assert_eq!(t.duplicates()[&id("me")].accepted_incarnation, 99);
    assert_eq!(t.offer(est("a", 1, 0, 11.0), 10.0), Err(Reject::FromFuture));
    assert_eq!(t.offer(est("a", 1, 0, 7.0), 10.0), Err(Reject::TooOld));
    let mut t = PeerTable::new(
        id("me"),
        1,
        PeerTableConfig {
            members: Some([id("a")].into_iter().collect()),
            ..config()
        },
    );
    assert_eq!(
        t.offer(est("b", 1, 0, 10.0), 10.0),
        Err(Reject::UnknownRobot)
    );
    assert!(t.offer(est("a", 1, 0, 10.0), 10.0).is_ok());
}

#[test]
fn bytes_are_decoded_strictly_and_counted() {
    let mut t = table();
    let a = id("a");
    let good = wire::encode(&est("a", 1, 0, 10.0));
    assert_eq!(t.offer_bytes(&a, &good, 10.0), Ok(Accepted::New));
    assert_eq!(
        t.offer_bytes(&id("b"), &wire::encode(&est("a", 1, 1, 10.0)), 10.0)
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
    let mut nan = est("a", 1, 2, 10.0);
    nan.voltage = f64::NAN;
    assert_eq!(
        t.offer_bytes(&a, &wire::encode(&nan), 10.0)
            .map_err(|e| e.0),
        Err(Reject::NonFinite)
    );
    let mut trailing = wire::encode(&est("a", 1, 3, 10.0));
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
    assert!(t.offer(est("a", 1, 0, 10.0), 10.0).is_ok());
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
    let mut relaxed = PeerTable::new(
        id("me"),
        1,
        PeerTableConfig {
            require_liveliness: false,
            ..config()
        },
    );
    assert!(relaxed.offer(est("a", 1, 0, 10.0), 10.0).is_ok());
    assert_eq!(relaxed.view_len(10.0), 1);
}

#[test]
fn counter_names_are_unique_and_in_declaration_order() {
    for (i, r) in Reject::ALL.iter().enumerate() {
        assert_eq!(r.index(), i);
    }
    for (i, s) in Suspicion::ALL.iter().enumerate() {
        assert_eq!(s.index(), i);
    }
    let names: BTreeSet<&str> = Reject::ALL.iter().map(|r| r.as_str()).collect();
    assert_eq!(names.len(), Reject::ALL.len());
    assert!(names.contains("seq_jump") && names.contains("seq_conflict"));
    let names: BTreeSet<&str> = Suspicion::ALL.iter().map(|s| s.as_str()).collect();
    assert_eq!(names.len(), Suspicion::ALL.len());
}
