//! How long a quarantine lasts, what lifts it, and what the status shows meanwhile.

use super::*;

/// The next estimate of `h` with a `t_a` 5 s off its model.
fn lie(h: &mut Honest, dt: f64) -> Estimate {
    let mut e = h.step(dt, Phase::Mission);
    e.t_a += 5.0;
    e
}

fn offer_at(t: &mut PeerTable, e: Estimate) {
    let now = e.stamp;
    assert!(t.offer(e, now).is_ok(), "accepted at {now}");
}

/// Steps `h` honestly up to stamp `until`, offering every estimate.
fn honest_until(t: &mut PeerTable, h: &mut Honest, until: f64) {
    while h.e.stamp + 1.0 <= until {
        offer_at(t, h.step(1.0, Phase::Mission));
    }
}

#[test]
fn quarantine_expires_and_doubles_per_offence() {
    let mut t = patient_table();
    let mut h = Honest::new("a", TABLE_5_1, 8.0, 7.3);
    honest_until(&mut t, &mut h, 9.0);
    offer_at(&mut t, lie(&mut h, 1.0));
    let q = *t.quarantine(&id("a"), 10.0).expect("quarantined");
    assert_eq!((q.since, q.until, q.offences), (10.0, 70.0, 1));
    honest_until(&mut t, &mut h, 69.0);
    assert!(t.quarantine(&id("a"), 69.9).is_some());
    assert_eq!(t.view_len(69.9), 0);
    assert_eq!(t.view_len(70.0), 1, "expired");
    let mut start = 80.0;
    for (offences, length) in [(2, 120.0), (3, 240.0), (4, 480.0), (5, 960.0), (6, 960.0)] {
        honest_until(&mut t, &mut h, start - 1.0);
        offer_at(&mut t, lie(&mut h, 1.0));
        let q = *t.quarantine(&id("a"), start).expect("quarantined");
        assert_eq!(
            (q.since, q.until, q.offences),
            (start, start + length, offences)
        );
        assert_eq!(t.get(&id("a")).map(PeerEntry::offences), Some(offences));
        start += length;
    }
    assert_eq!(t.suspicion_count(Suspicion::InconsistentArrival), 6);
}

#[test]
fn a_verdict_during_a_quarantine_extends_it() {
    let mut t = patient_table();
    let mut h = Honest::new("a", TABLE_5_1, 8.0, 7.3);
    honest_until(&mut t, &mut h, 9.0);
    offer_at(&mut t, lie(&mut h, 1.0));
    honest_until(&mut t, &mut h, 49.0);
    offer_at(&mut t, lie(&mut h, 1.0));
    let q = *t.quarantine(&id("a"), 50.0).expect("quarantined");
    assert_eq!((q.since, q.until, q.offences), (10.0, 110.0, 1));
    assert_eq!(t.suspicion_count(Suspicion::InconsistentArrival), 2);
    honest_until(&mut t, &mut h, 110.0);
    assert!(t.quarantine(&id("a"), 109.9).is_some());
    assert_eq!(t.view_len(110.0), 1);
}

#[test]
fn a_restart_lifts_the_quarantine_but_not_the_offences() {
    let mut t = patient_table();
    let mut h = Honest::new("a", TABLE_5_1, 8.0, 7.3);
    honest_until(&mut t, &mut h, 9.0);
    offer_at(&mut t, lie(&mut h, 1.0));
    assert!(t.quarantine(&id("a"), 10.0).is_some());
    t.liveliness(&id("a"), false);
    t.liveliness(&id("a"), true);
    h.e.incarnation = 2;
    h.e.seq = 0;
    let e = h.step(1.0, Phase::Mission);
    assert_eq!(t.offer(e, 11.0), Ok(Accepted::Restart { previous: 1 }));
    assert_eq!(t.quarantine(&id("a"), 11.0), None);
    assert_eq!(t.view_len(11.0), 1);
    offer_at(&mut t, lie(&mut h, 1.0));
    let q = *t.quarantine(&id("a"), 12.0).expect("quarantined");
    assert_eq!((q.until, q.offences), (12.0 + 120.0, 2), "second offence");
}

#[test]
fn a_restart_clears_the_history() {
    // A constant voltage for 50 s, a restart, 50 s more: no window spans the restart.
    let mut t = patient_table();
    let mut e = est("a", 1, 0, 0.0);
    feed_clean(&mut t, e.clone());
    e.seq = 1;
    e.stamp = 50.0;
    feed_clean(&mut t, e.clone());
    t.liveliness(&id("a"), false);
    t.liveliness(&id("a"), true);
    e.incarnation = 2;
    e.seq = 0;
    e.stamp = 51.0;
    assert_eq!(
        t.offer(e.clone(), 51.0),
        Ok(Accepted::Restart { previous: 1 })
    );
    e.seq = 1;
    e.stamp = 101.0;
    feed_clean(&mut t, e);
}

#[test]
fn quarantined_peers_leave_the_view_but_not_the_status() {
    let mut t = patient_table();
    let mut a = Honest::new("a", TABLE_5_1, 8.0, 7.3);
    let mut b = Honest::new("b", TABLE_5_2, 8.0, 7.3);
    offer_at(&mut t, lie(&mut a, 1.0));
    offer_at(&mut t, b.step(1.0, Phase::Mission));
    let mut out = Vec::new();
    t.view(1.0, &mut out);
    assert_eq!(out.iter().map(|p| p.id).collect::<Vec<_>>(), ["b"]);
    assert_eq!(t.view_len(1.0), 1);
    // Its estimates are still accepted and judged.
    let e = a.step(1.0, Phase::Mission);
    assert_eq!(t.offer(e, 2.0), Ok(Accepted::Update));
    offer_at(&mut t, lie(&mut a, 1.0));
    assert_eq!(t.suspicion_count(Suspicion::InconsistentArrival), 2);
    let summary = t.summary(3.0);
    let line = summary
        .iter()
        .find(|s| s.robot == &id("a"))
        .expect("listed");
    assert!(!line.in_view);
    assert_eq!(line.entry.map(|e| e.estimate.seq), Some(3));
    let q = line.quarantine.expect("shown");
    assert_eq!(
        (q.reason, q.since, q.until, q.offences),
        (Suspicion::InconsistentArrival, 1.0, 63.0, 1)
    );
    let counts: BTreeMap<&str, u64> = t.suspicions().map(|(s, n)| (s.as_str(), n)).collect();
    assert_eq!(counts["inconsistent_arrival"], 2);
    assert_eq!(counts["not_discharging"], 0);
    let other = summary
        .iter()
        .find(|s| s.robot == &id("b"))
        .expect("listed");
    assert!(other.in_view && other.quarantine.is_none());
}
