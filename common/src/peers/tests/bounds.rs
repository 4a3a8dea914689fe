//! The table's bounds: a flood of invented ids, tokens beyond the cap, robots never seen alive.

use super::*;

fn bounded(max_robots: usize) -> PeerTable {
    PeerTable::new(
        id("me"),
        99,
        PeerTableConfig {
            max_robots,
            require_liveliness: false,
            ..config()
        },
    )
}

#[test]
fn a_flood_of_ids_stops_at_the_cap() {
    let mut t = bounded(64);
    for i in 0..10_000u64 {
        let _ = t.offer(est(&format!("fake{i}"), 1, 1, 10.0), 10.0);
    }
    assert_eq!(t.summary(10.0).len(), 64);
    assert_eq!(t.rejected_count(Reject::TableFull), 10_000 - 64);
    assert_eq!(t.view_len(10.0), 64);
}

#[test]
fn a_new_robot_displaces_the_longest_silent_stale_one() {
    let mut t = bounded(3);
    for (i, at) in [(0, 1.0), (1, 2.0), (2, 3.0)] {
        t.offer(est(&format!("old{i}"), 1, 1, at), at)
            .expect("room");
    }
    // At 2.9 nobody is stale (max_age 2 s): no room.
    assert_eq!(t.offer(est("new", 1, 1, 2.9), 2.9), Err(Reject::TableFull));
    // At 4.5 old0 (1.0) and old1 (2.0) are stale: old0, the longest silent, gives way.
    assert_eq!(t.offer(est("new", 1, 1, 4.5), 4.5), Ok(Accepted::New));
    assert!(t.get(&id("old0")).is_none());
    assert!(t.get(&id("old1")).is_some());
}

#[test]
fn a_stale_robot_whose_token_is_up_is_not_displaced() {
    let mut t = bounded(1);
    t.offer(est("a", 1, 1, 1.0), 1.0).expect("room");
    t.liveliness(&id("a"), true);
    assert_eq!(t.offer(est("b", 1, 1, 9.0), 9.0), Err(Reject::TableFull));
    t.liveliness(&id("a"), false);
    assert_eq!(t.offer(est("b", 1, 1, 9.0), 9.0), Ok(Accepted::New));
}

#[test]
fn tokens_beyond_the_cap_or_of_strangers_are_not_recorded() {
    let mut t = bounded(8);
    for i in 0..2_000 {
        t.liveliness(&id(&format!("tok{i}")), true);
    }
    assert_eq!(t.summary(0.0).len(), 8);
    assert_eq!(t.liveliness_refused(), 2_000 - 8);

    let mut members = PeerTable::new(
        id("me"),
        99,
        PeerTableConfig {
            members: Some([id("a")].into_iter().collect()),
            ..config()
        },
    );
    members.liveliness(&id("stranger"), true);
    members.liveliness(&id("a"), true);
    assert_eq!(members.liveliness_refused(), 1);
    assert_eq!(members.summary(0.0).len(), 1);
}

#[test]
fn prune_forgets_robots_never_seen_alive() {
    let mut t = bounded(16);
    t.offer(est("silent", 1, 1, 1.0), 1.0).expect("room");
    t.offer(est("alive", 1, 1, 1.0), 1.0).expect("room");
    t.liveliness(&id("alive"), true);
    t.prune(5.0, 10.0);
    assert_eq!(t.summary(5.0).len(), 2, "nobody silent for 10 s yet");
    t.prune(20.0, 10.0);
    let left: Vec<String> = t
        .summary(20.0)
        .iter()
        .map(|p| p.robot.to_string())
        .collect();
    assert_eq!(left, ["alive"]);
}
