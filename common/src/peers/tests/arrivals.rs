//! A charging peer's arrival: the next robot keeps `δ_t` from it, so the view carries it as
//! `t_a = t_arrived − now`.

use super::*;

/// A charging estimate of robot `a` at `stamp`, at `position`.
fn charging(seq: u64, stamp: f64, position: [f64; 2]) -> Estimate {
    let mut e = est("a", 1, seq, stamp);
    e.phase = Phase::Charging;
    e.position = position;
    e.t_a = consistent_t_a(&exp(&e), e.voltage, e.v_m);
    e
}

fn sited() -> PeerTable {
    PeerTable::new(
        id("me"),
        99,
        PeerTableConfig {
            station: Some(PeerSite {
                center: [0.0, 0.0],
                radius: 0.2,
                max_speed: 1.0,
            }),
            ..config()
        },
    )
}

#[test]
fn the_first_charging_estimate_marks_the_arrival_and_later_ones_keep_it() {
    let mut t = sited();
    t.liveliness(&id("a"), true);
    assert!(t.offer(est("a", 1, 1, 10.0), 10.0).is_ok());
    assert!(
        view(&t, 10.0)[0].1 > 0.0,
        "on its mission: the reported T_a"
    );
    assert!(t.offer(charging(2, 11.0, [0.1, 0.0]), 11.0).is_ok());
    assert!(t.offer(charging(3, 12.0, [0.1, 0.0]), 12.0).is_ok());
    // Arrived at 11 s, seen at 12.5 s: 1.5 s ago.
    assert!((view(&t, 12.5)[0].1 + 1.5).abs() < 1e-12);
    // Out again: its T_a is its own once more.
    assert!(t.offer(est("a", 1, 4, 13.0), 13.0).is_ok());
    assert!(view(&t, 13.0)[0].1 > 0.0);
}

#[test]
fn a_peer_first_seen_charging_arrived_when_first_seen() {
    let mut t = sited();
    t.liveliness(&id("a"), true);
    assert!(t.offer(charging(1, 20.0, [0.0, 0.1]), 20.0).is_ok());
    assert!((view(&t, 21.0)[0].1 + 1.0).abs() < 1e-12);
}

#[test]
fn a_charging_claim_away_from_the_station_is_no_arrival() {
    let mut t = sited();
    t.liveliness(&id("a"), true);
    assert!(t.offer(charging(1, 20.0, [3.0, 3.0]), 20.0).is_ok());
    let t_a = view(&t, 20.0)[0].1;
    assert!(
        t_a > 0.0,
        "the reported T_a, which the spacing ignores: {t_a}"
    );
}
