//! One battery model per table: the other model's estimates are refused and never mixed into
//! the arrival table; the linear model's own estimates are judged by (4.12). With
//! `keep_arrival`, a peer that has left the station still shows its arrival.

use super::*;
use crate::battery::TABLE_4_1;
use crate::wire::ModelKind;

/// A self-consistent linear estimate: `E` 12 V, `E_min` 10.5 V, `T_L` (4.12).
fn linear(robot: &str, seq: u64, stamp: f64, e: f64, phase: Phase, position: [f64; 2]) -> Estimate {
    let e_min = 10.5;
    Estimate {
        robot: id(robot),
        seq,
        incarnation: 1,
        stamp,
        position,
        voltage: e,
        v_m: e_min,
        t_a: TABLE_4_1.arrival_time(e, e_min),
        phase,
        discharge: TABLE_4_1.into(),
    }
}

fn linear_table(keep_arrival: Option<f64>) -> PeerTable {
    PeerTable::new(
        id("me"),
        99,
        PeerTableConfig {
            model: ModelKind::Linear,
            keep_arrival,
            station: Some(PeerSite {
                center: [0.0, 0.0],
                radius: 0.2,
                max_speed: 0.3,
            }),
            ..config()
        },
    )
}

#[test]
fn an_estimate_of_the_other_model_is_refused_and_counted() {
    // An exponential table refuses a linear estimate ...
    let mut t = table();
    t.liveliness(&id("a"), true);
    let e = linear("a", 1, 10.0, 12.0, Phase::Mission, [1.0, 0.0]);
    assert_eq!(t.offer(e.clone(), 10.0), Err(Reject::OtherModel));
    assert_eq!(t.rejected_count(Reject::OtherModel), 1);
    assert!(t.get(&id("a")).is_none(), "never stored");
    assert_eq!(t.view_len(10.0), 0);
    // ... also as bytes, and a linear table refuses an exponential one.
    assert!(t.offer_bytes(&id("a"), &wire::encode(&e), 10.0).is_err());
    assert_eq!(t.rejected_count(Reject::OtherModel), 2);
    let mut l = linear_table(None);
    l.liveliness(&id("b"), true);
    assert_eq!(l.offer(est("b", 1, 1, 10.0), 10.0), Err(Reject::OtherModel));
    assert_eq!(l.rejected_count(Reject::OtherModel), 1);
    assert!(l.get(&id("b")).is_none());
    // Its own model is accepted.
    l.liveliness(&id("a"), true);
    assert!(l.offer(e, 10.0).is_ok());
    assert_eq!(l.view_len(10.0), 1);
}

#[test]
fn an_honest_linear_peer_passes_and_a_pinned_t_l_does_not() {
    let mut t = linear_table(None);
    t.liveliness(&id("a"), true);
    // Discharging at k_e for 200 s: never suspected.
    for k in 0..=200u32 {
        let s = f64::from(k);
        let e = linear(
            "a",
            u64::from(k) + 1,
            s,
            13.0 - TABLE_4_1.k_e() * s,
            Phase::Mission,
            [1.0, 0.0],
        );
        assert!(t.offer(e, s).is_ok());
    }
    assert_eq!(t.suspicions().map(|(_, n)| n).sum::<u64>(), 0);
    assert_eq!(t.view_len(200.0), 1);
    // A T_L that is not (E − E_min)/k_e is inconsistent.
    let mut bad = linear("a", 202, 201.0, 10.6, Phase::Mission, [1.0, 0.0]);
    bad.t_a += 5.0;
    assert!(t.offer(bad, 201.0).is_ok());
    assert_eq!(t.suspicion_count(Suspicion::InconsistentArrival), 1);
    // E_min below E_lb is below the floor.
    let mut t = linear_table(None);
    let mut low = linear("b", 1, 1.0, 12.0, Phase::Mission, [1.0, 0.0]);
    low.v_m = 9.9;
    low.t_a = TABLE_4_1.arrival_time(low.voltage, low.v_m);
    assert!(t.offer(low, 1.0).is_ok());
    assert_eq!(t.suspicion_count(Suspicion::VmBelowFloor), 1);
}

/// The view's phase and `t_a` per peer.
struct Seen {
    phase: Phase,
    t_a: f64,
}

fn seen(t: &PeerTable, now: f64) -> Vec<Seen> {
    let mut v = Vec::new();
    t.view(now, &mut v);
    v.iter()
        .map(|p| Seen {
            phase: p.phase,
            t_a: p.t_a,
        })
        .collect()
}

#[test]
fn a_departed_arrival_stays_in_the_view_for_keep_arrival() {
    for keep in [None, Some(20.0)] {
        let mut t = linear_table(keep);
        t.liveliness(&id("a"), true);
        let inside = [0.1, 0.0];
        assert!(t
            .offer(linear("a", 1, 10.0, 11.0, Phase::Charging, inside), 10.0)
            .is_ok());
        assert!(t
            .offer(linear("a", 2, 14.0, 13.0, Phase::Charging, inside), 14.0)
            .is_ok());
        // Left at 15 s.
        assert!(t
            .offer(linear("a", 3, 15.0, 13.1, Phase::Mission, [0.3, 0.0]), 15.0)
            .is_ok());
        let v = seen(&t, 16.0);
        match keep {
            None => {
                assert_eq!(v[0].phase, Phase::Mission, "FW1: its own T_a once out");
                assert!(v[0].t_a > 0.0);
            }
            Some(_) => {
                assert_eq!(v[0].phase, Phase::Charging);
                assert!(
                    (v[0].t_a + 6.0).abs() < 1e-12,
                    "arrived 6 s ago: {}",
                    v[0].t_a
                );
            }
        }
        // δ_t after the arrival it is its own T_L again.
        assert_eq!(
            seen(&t, 30.5).len(),
            0,
            "stale by now without newer estimates"
        );
        assert!(t
            .offer(linear("a", 4, 30.5, 12.9, Phase::Mission, [1.0, 0.0]), 30.5)
            .is_ok());
        let v = seen(&t, 30.5);
        assert_eq!(v[0].phase, Phase::Mission);
        assert!(v[0].t_a > 0.0);
    }
}
