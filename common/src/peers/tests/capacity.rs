//! The capacity limit of the fleet in view, (5.38) with the fastest discharger (5.41).

use super::*;

/// s, `T_a,full` (5.19) by hand.
fn t_a_full_by_hand(d: &Discharge) -> f64 {
    (d.k_b / (d.k_b + d.v_lb - d.v0)).ln() / d.k_e
}

fn peer(robot: &str, d: Discharge, phase: Phase) -> Estimate {
    let mut e = Honest::new(robot, d, 8.0, 7.3).e;
    e.phase = phase;
    e
}

/// Table 5.2 (k_e 0.00195 1/s, k_b 1.1911 V, V0 8.1 V, V_lb 7.2 V, T_ch 25 s, N 7): we are
/// the fastest discharger among six slower peers, one of them charging.
#[test]
fn table_5_2_fleet_matches_5_38_by_hand() {
    let slower = [
        TABLE_5_1,
        Discharge {
            k_e: 0.0015,
            ..TABLE_5_2
        },
        Discharge {
            k_e: 0.0018,
            ..TABLE_5_2
        },
        Discharge {
            k_b: 1.0,
            ..TABLE_5_2
        },
        Discharge {
            k_e: 0.0019,
            ..TABLE_5_2
        },
        Discharge {
            k_b: 1.1,
            k_e: 0.0016,
            ..TABLE_5_2
        },
    ];
    let mut t = patient_table();
    for (i, d) in slower.iter().enumerate() {
        assert!(t_a_full_by_hand(d) > t_a_full_by_hand(&TABLE_5_2));
        let phase = if i == 0 {
            Phase::Charging
        } else {
            Phase::Mission
        };
        feed_clean(&mut t, peer(&format!("p{i}"), *d, phase));
    }
    let cap = t.capacity(0.0, &TABLE_5_2, 25.0);
    let hand = (t_a_full_by_hand(&TABLE_5_2) + 25.0) / 7.0;
    assert_eq!(cap.robots, 7);
    assert_eq!(cap.neediest, None);
    assert!(
        (cap.delta_t_cr - hand).abs() < 1e-9,
        "{} vs {hand}",
        cap.delta_t_cr
    );
    assert!((cap.delta_t_cr - 106.8).abs() < 0.05, "{}", cap.delta_t_cr);
}

#[test]
fn a_faster_peer_sets_the_limit() {
    let mut t = patient_table();
    feed_clean(&mut t, peer("fast", TABLE_5_2, Phase::Returning));
    let cap = t.capacity(0.0, &TABLE_5_1, 25.0);
    assert_eq!(cap.robots, 2);
    assert_eq!(cap.neediest, Some(id("fast")));
    let hand = (t_a_full_by_hand(&TABLE_5_2) + 25.0) / 2.0;
    assert!((cap.delta_t_cr - hand).abs() < 1e-9);
}

#[test]
fn quarantined_and_stale_peers_do_not_count() {
    let mut t = table();
    let mut liar = peer("liar", TABLE_5_2, Phase::Mission);
    liar.t_a += 10.0;
    t.liveliness(&id("liar"), true);
    t.liveliness(&id("slow"), true);
    assert!(t.offer(liar, 0.0).is_ok());
    feed_clean(&mut t, peer("slow", TABLE_5_1, Phase::Mission));
    let alone = |n: f64| (t_a_full_by_hand(&TABLE_5_1) + 25.0) / n;
    let cap = t.capacity(0.0, &TABLE_5_1, 25.0);
    assert_eq!((cap.robots, cap.neediest.clone()), (2, None));
    assert!((cap.delta_t_cr - alone(2.0)).abs() < 1e-9);
    // Past max_age the slow peer is out too.
    let cap = t.capacity(2.5, &TABLE_5_1, 25.0);
    assert_eq!((cap.robots, cap.neediest), (1, None));
    assert!((cap.delta_t_cr - alone(1.0)).abs() < 1e-9);
}
