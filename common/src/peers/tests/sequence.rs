//! Sequence jumps, stamp regression and two sources speaking as one incarnation.

use super::*;

#[test]
fn seq_near_u64_max_is_refused_and_the_real_robot_goes_on() {
    let mut t = table();
    t.liveliness(&id("a"), true);
    assert!(t.offer(est("a", 1, 10, 10.0), 10.0).is_ok());
    // A hijacker reusing the public incarnation with a huge seq.
    for seq in [u64::MAX, u64::MAX - 1, 1 << 63] {
        assert_eq!(t.offer(est("a", 1, seq, 10.1), 10.1), Err(Reject::SeqJump));
    }
    assert_eq!(t.rejected_count(Reject::SeqJump), 3);
    assert_eq!(
        t.get(&id("a")).map(|e| e.estimate.seq),
        Some(10),
        "untouched"
    );
    // The real robot is not locked out.
    assert_eq!(t.offer(est("a", 1, 11, 10.2), 10.2), Ok(Accepted::Update));
    assert_eq!(t.view_len(10.2), 1);
}

#[test]
fn seq_may_advance_with_the_receivers_time() {
    let mut t = table();
    t.liveliness(&id("a"), true);
    assert!(t.offer(est("a", 1, 0, 10.0), 10.0).is_ok());
    // At no elapsed time only the slack.
    assert_eq!(t.offer(est("a", 1, 65, 10.0), 10.0), Err(Reject::SeqJump));
    assert_eq!(t.offer(est("a", 1, 64, 10.0), 10.0), Ok(Accepted::Update));
    // The stamp freezes (telemetry lost), the receiver's clock runs: 64 + 50 × 1 s.
    assert_eq!(
        t.offer(est("a", 1, 64 + 115, 10.0), 11.0),
        Err(Reject::SeqJump)
    );
    assert_eq!(
        t.offer(est("a", 1, 64 + 114, 10.0), 11.0),
        Ok(Accepted::Update)
    );
    // A stamp far ahead does not buy seq: the rate is on the receiver's clock.
    assert_eq!(
        t.offer(est("a", 1, 178 + 65, 11.5), 11.0),
        Err(Reject::SeqJump)
    );
}

#[test]
fn long_gossip_gaps_are_not_jumps() {
    let mut t = table();
    t.liveliness(&id("a"), true);
    assert!(t.offer(est("a", 1, 0, 10.0), 10.0).is_ok());
    // 100 s lost at 10 estimates per second.
    assert_eq!(
        t.offer(est("a", 1, 1000, 110.0), 110.0),
        Ok(Accepted::Update)
    );
}

#[test]
fn stamp_going_backwards_is_out_of_order() {
    let mut t = table();
    t.liveliness(&id("a"), true);
    assert!(t.offer(est("a", 1, 5, 10.0), 10.0).is_ok());
    assert_eq!(t.offer(est("a", 1, 6, 9.9), 10.1), Err(Reject::OutOfOrder));
    assert_eq!(
        t.get(&id("a")).map(|e| e.estimate.seq),
        Some(5),
        "untouched"
    );
    // Several estimates may carry the same stamp.
    assert_eq!(t.offer(est("a", 1, 6, 10.0), 10.1), Ok(Accepted::Update));
    assert_eq!(t.offer(est("a", 1, 7, 10.0), 10.2), Ok(Accepted::Update));
    assert_eq!(t.rejected_count(Reject::OutOfOrder), 1);
}

#[test]
fn same_seq_other_content_is_contested() {
    let mut t = table();
    t.liveliness(&id("a"), true);
    let first = est("a", 1, 5, 10.0);
    assert!(t.offer(first.clone(), 10.0).is_ok());
    let mut rival = first.clone();
    rival.position = [3.0, 4.0];
    assert_eq!(t.offer(rival, 10.1), Err(Reject::SeqConflict));
    let d = t.duplicates().get(&id("a")).expect("reported");
    assert_eq!((d.accepted_incarnation, d.rival_incarnation), (1, 1));
    assert_eq!(d.rejected, 1);
    let q = t.quarantine(&id("a"), 10.1).copied().expect("quarantined");
    assert_eq!(
        (q.reason, q.since, q.offences),
        (Suspicion::Contested, 10.1, 1)
    );
    assert_eq!(t.suspicion_count(Suspicion::Contested), 1);
    assert_eq!(t.view_len(10.1), 0);
    assert_eq!(
        t.get(&id("a")).map(|e| &e.estimate),
        Some(&first),
        "untouched"
    );
    // The identical content is a replay, not a conflict.
    assert_eq!(t.offer(first, 10.2), Err(Reject::DuplicateSeq));
    assert_eq!(t.duplicates()[&id("a")].rejected, 1);
    assert_eq!(t.suspicion_count(Suspicion::Contested), 1);
}

#[test]
fn any_field_makes_a_conflict() {
    let base = est("a", 1, 5, 10.0);
    let variants: [fn(&mut Estimate); 6] = [
        |e| e.stamp += 0.1,
        |e| e.voltage -= 0.001,
        |e| e.v_m += 0.01,
        |e| e.phase = Phase::Returning,
        |e| exp_mut(e).k_e *= 1.01,
        |e| e.t_a += 0.1,
    ];
    for change in variants {
        let mut t = table();
        assert!(t.offer(base.clone(), 10.0).is_ok());
        let mut other = base.clone();
        change(&mut other);
        assert_eq!(t.offer(other, 10.1), Err(Reject::SeqConflict));
    }
}
