//! Rival incarnations: whoever speaks first under a robot id, the other stays in the view.

use super::*;

/// `est` with another `t_a`, to tell two streams apart in the view (consistent with `v_m`).
fn est_vm(robot: &str, inc: u64, seq: u64, stamp: f64, v_m: f64) -> Estimate {
    Estimate {
        v_m,
        t_a: consistent_t_a(&TABLE_5_1, 7.9, v_m),
        ..est(robot, inc, seq, stamp)
    }
}

fn sorted_t_a(t: &PeerTable, now: f64) -> Vec<f64> {
    let mut v: Vec<f64> = view(t, now).into_iter().map(|(_, t_a)| t_a).collect();
    v.sort_by(f64::total_cmp);
    v
}

#[test]
fn the_real_robot_behind_an_impostor_that_spoke_first_stays_in_the_view() {
    let mut t = table();
    t.liveliness(&id("a"), true);
    // The impostor's incarnation 66 arrives first and is followed.
    assert_eq!(
        t.offer(est_vm("a", 66, 1, 10.0, 7.3), 10.0),
        Ok(Accepted::New)
    );
    // The real robot is refused as `a`'s estimate, reported, and followed as a rival.
    assert_eq!(
        t.offer(est("a", 1, 1, 10.1), 10.1),
        Err(Reject::IncarnationConflict)
    );
    assert_eq!(t.duplicates()[&id("a")].rival_incarnation, 1);
    assert_eq!(t.rivals(&id("a")).len(), 1);
    let both = [
        consistent_t_a(&TABLE_5_1, 7.9, 7.4),
        consistent_t_a(&TABLE_5_1, 7.9, 7.3),
    ];
    let seen = sorted_t_a(&t, 10.1);
    assert_eq!(seen.len(), 2, "both incarnations constrain the step");
    assert!((seen[0] - both[0]).abs() < 0.2 && (seen[1] - both[1]).abs() < 0.2);
    assert_eq!(t.view_len(10.1), 2);
    assert_eq!(t.rivals_in_view(&id("a"), 10.1), 1);
    assert_eq!(t.capacity(10.1, &TABLE_5_1, 30.0).robots, 3);
    // The rival stream updates under its own ordering.
    assert_eq!(
        t.offer(est("a", 1, 2, 10.2), 10.2),
        Err(Reject::IncarnationConflict)
    );
    assert_eq!(t.rivals(&id("a"))[0].estimate.seq, 2);
    // The impostor goes silent: the real robot becomes the followed stream, no rival left.
    assert_eq!(
        t.offer(est("a", 1, 3, 12.5), 12.5),
        Ok(Accepted::Restart { previous: 66 })
    );
    assert!(t.rivals(&id("a")).is_empty());
    assert_eq!(t.view_len(12.5), 1);
}

#[test]
fn a_rival_follows_the_same_rules_as_any_stream() {
    let mut t = table();
    t.liveliness(&id("a"), true);
    t.offer(est("a", 1, 10, 10.0), 10.0).expect("followed");
    let _ = t.offer(est_vm("a", 2, 5, 10.0, 7.3), 10.0);
    // Replays, older seqs, huge seq jumps, stale and future stamps move nothing.
    for (e, now) in [
        (est_vm("a", 2, 5, 10.0, 7.3), 10.1),
        (est_vm("a", 2, 4, 10.1, 7.3), 10.1),
        (est_vm("a", 2, u64::MAX, 10.1, 7.3), 10.1),
        (est_vm("a", 2, 6, 5.0, 7.3), 10.1),
        (est_vm("a", 2, 7, 30.0, 7.3), 10.1),
    ] {
        assert!(t.offer(e, now).is_err());
    }
    assert_eq!(t.rivals(&id("a"))[0].estimate.seq, 5);
    // An implausible rival (its `t_a` no arrival time of its voltage) is quarantined: out of
    // the view, the followed stream stays.
    let mut liar = est_vm("a", 2, 8, 10.2, 7.3);
    liar.t_a = 5_000.0;
    let _ = t.offer(liar, 10.2);
    assert!(t.rivals(&id("a"))[0].quarantine(10.2).is_some());
    assert_eq!(view(&t, 10.2).len(), 1);
    // The token going down removes every stream of the id.
    t.liveliness(&id("a"), false);
    assert!(view(&t, 10.3).is_empty());
}

#[test]
fn rivals_are_bounded_per_id_and_make_room_when_stale() {
    let mut t = table();
    t.liveliness(&id("a"), true);
    t.offer(est("a", 1, 1, 10.0), 10.0).expect("followed");
    for inc in 2..20 {
        let _ = t.offer(est("a", inc, 1, 10.0), 10.0);
    }
    assert_eq!(t.rivals(&id("a")).len(), MAX_RIVALS);
    let kept: Vec<u64> = t
        .rivals(&id("a"))
        .iter()
        .map(|s| s.estimate.incarnation)
        .collect();
    assert_eq!(
        kept,
        [2, 3],
        "the first rivals keep their place while fresh"
    );
    // The followed stream keeps talking; rival 2 goes stale, and 42 takes its place.
    t.offer(est("a", 1, 2, 11.0), 11.0).expect("followed");
    let _ = t.offer(est("a", 3, 2, 12.1), 12.1);
    t.offer(est("a", 1, 3, 12.1), 12.1).expect("followed");
    let _ = t.offer(est("a", 42, 1, 12.2), 12.2);
    let mut kept: Vec<u64> = t
        .rivals(&id("a"))
        .iter()
        .map(|s| s.estimate.incarnation)
        .collect();
    kept.sort_unstable();
    assert_eq!(kept, [3, 42]);
    // Pruning forgets silent rivals.
    t.prune(100.0, 10.0);
    assert!(t.rivals(&id("a")).is_empty());
}

#[test]
fn a_second_robot_with_our_own_id_is_in_our_view() {
    let mut t = table();
    assert_eq!(
        t.offer(est("me", 5, 1, 10.0), 10.0),
        Err(Reject::OwnRobotId)
    );
    assert_eq!(t.duplicates()[&id("me")].rival_incarnation, 5);
    assert_eq!(
        view(&t, 10.0).len(),
        1,
        "the other `me` constrains our step"
    );
    // Our own incarnation echoed back is no rival.
    assert_eq!(
        t.offer(est("me", 99, 1, 10.1), 10.1),
        Err(Reject::OwnRobotId)
    );
    assert_eq!(t.rivals(&id("me")).len(), 1);
}

#[test]
fn a_lying_impostor_that_spoke_first_loses_the_id_to_the_robot_that_does_not() {
    let mut t = table();
    t.liveliness(&id("a"), true);
    // The impostor's first estimate lies about its arrival time: followed, and quarantined.
    let mut liar = est("a", 66, 1, 10.0);
    liar.t_a = 5_000.0;
    assert_eq!(t.offer(liar, 10.0), Ok(Accepted::New));
    assert!(t.quarantine(&id("a"), 10.0).is_some());
    // The real robot's first estimate, refused as the id's, is followed as a rival in good
    // standing: it takes over the id.
    let _ = t.offer(est("a", 1, 1, 10.1), 10.1);
    assert_eq!(t.get(&id("a")).map(|e| e.estimate.incarnation), Some(1));
    assert_eq!(t.rivals(&id("a"))[0].estimate.incarnation, 66);
    let d = &t.duplicates()[&id("a")];
    assert_eq!((d.accepted_incarnation, d.rival_incarnation), (1, 66));
    // From now on the real robot's estimates are the robot's (the station logs them).
    assert_eq!(t.offer(est("a", 1, 2, 10.2), 10.2), Ok(Accepted::Update));
    let mut liar = est("a", 66, 2, 10.2);
    liar.t_a = 5_000.0;
    assert_eq!(t.offer(liar, 10.2), Err(Reject::IncarnationConflict));
    assert_eq!(view(&t, 10.2).len(), 1, "the liar stays out of the view");
}
