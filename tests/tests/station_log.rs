//! The station's durable log, tried hard: SIGKILL during bursts of events, every kind of damage
//! to the file, and a full disk (a small tmpfs). Each with the exact outcome, read back by
//! `homeward-station log --check` and by a restarted station.
//!
//! The full-disk test mounts a tmpfs, so it needs root (CI runs as root).

use std::path::{Path, PathBuf};
use std::process::Command;

use homeward_common::occupancy::OccupancyEvent;
use homeward_station::eventlog::{
    decode_line, quarantine_path, read_quarantine, EventLog, Finding, LogRecord,
};
use homeward_station::service::status::StationStatus;
use homeward_tests::station::{
    script_base, test_session, wait_for, EventFeed, FakeAgent, ScratchDir, StationSpec,
    StationUnderTest, StatusFeed,
};
use zenoh::Session;

const FAR: [f64; 2] = [5.0, 5.0];
const IN: [f64; 2] = [0.1, 0.0];

fn spec<'a>(dir: &'a Path, fleet: &'a str, station: &'a str) -> StationSpec<'a> {
    StationSpec {
        fleet,
        station,
        dir,
        radius: 0.5,
        delta_t: 100.0,
        t_ch: 25.0,
        // Scripted stamps are an hour old (`script_base`).
        extra: &["--stale-after", "7200"],
    }
}

/// `homeward-station log --check --json` on `path`: exit code and findings.
fn check(path: &Path) -> (i32, Vec<Finding>) {
    let out = Command::new(homeward_tests::station_bin())
        .args(["log", "--check", "--json", "--path"])
        .arg(path)
        .output()
        .expect("run log --check");
    let findings = String::from_utf8(out.stdout)
        .expect("utf8")
        .lines()
        .map(|l| serde_json::from_str(l).expect("a finding as JSON"))
        .collect();
    (out.status.code().expect("exit code"), findings)
}

fn seqs(records: &[LogRecord]) -> Vec<u64> {
    records.iter().map(|r| r.seq).collect()
}

/// Starts the station on `log_dir` and waits for its first status.
async fn start(spec: &StationSpec<'_>, port: Option<u16>, run: u32) -> (StationUnderTest, Session) {
    let mut st = spec.spawn(port, run);
    let session = test_session(st.port).await;
    st.wait_alive(&session).await;
    (st, session)
}

async fn status(session: &Session, st: &StationUnderTest) -> StationStatus {
    StatusFeed::status(session, st).await.next().await
}

/// Arrivals and departures of robot `a`, `n` records, written by the log itself.
fn write_log(path: &Path, n: usize, t0: f64) -> Vec<String> {
    let (mut log, _) = EventLog::open(path, "dock").expect("opens");
    (0..n)
        .map(|i| {
            let t = t0 + 10.0 * i as f64;
            let event = if i % 2 == 0 {
                OccupancyEvent::Arrival {
                    t,
                    robot: "a".into(),
                    cycle: i as u32 / 2 + 1,
                    separation: None,
                }
            } else {
                OccupancyEvent::Departure {
                    t,
                    robot: "a".into(),
                    time_inside: 10.0,
                    lost: false,
                }
            };
            log.append(event).expect("append").1
        })
        .collect()
}

/// One damaged log: what `--check` says before, what the station says it found, the `seq` of
/// the next event, and what `--check` says after.
struct Damage {
    name: &'static str,
    /// The file's text from the four good lines.
    damage: fn(&[String]) -> String,
    /// `--check` findings before the station opens it (decoded from its JSON lines).
    before: fn(&[String]) -> Vec<Finding>,
    /// `log` status fields after the station opened it.
    restored: u64,
    lost_records: u64,
    quarantined_now: u64,
    corrupt_lines: u64,
    refused_records: u64,
    /// The next event's seq.
    next_seq: u64,
    /// `--check` findings after one more event.
    after: fn(&[String]) -> Vec<Finding>,
}

/// A damaged second line, left in place and skipped, its record lost.
fn second_line_corrupt(l: &[String]) -> Vec<Finding> {
    vec![
        Finding::CorruptLine {
            line: 2,
            offset: l[0].len() as u64,
            bytes: l[1].len() as u64,
            problem: "checksum mismatch".into(),
        },
        Finding::Gap { from: 2, to: 2 },
    ]
}

fn bytes_of(lines: &[String]) -> u64 {
    lines.iter().map(|l| l.len() as u64).sum()
}

fn damages() -> Vec<Damage> {
    vec![
        Damage {
            name: "torn tail",
            damage: |l| format!("{}{}{}{}", l[0], l[1], l[2], &l[3][..l[3].len() / 2]),
            before: |l| {
                vec![Finding::BadTail {
                    offset: bytes_of(&l[..3]),
                    bytes: (l[3].len() / 2) as u64,
                    records: 1,
                }]
            },
            restored: 3,
            lost_records: 1,
            quarantined_now: 1,
            corrupt_lines: 0,
            refused_records: 0,
            next_seq: 5,
            after: |_| vec![Finding::Gap { from: 4, to: 4 }],
        },
        Damage {
            name: "flipped byte in the last line",
            damage: |l| {
                format!(
                    "{}{}{}{}",
                    l[0],
                    l[1],
                    l[2],
                    l[3].replacen("\"a\"", "\"q\"", 1)
                )
            },
            before: |l| {
                vec![Finding::BadTail {
                    offset: bytes_of(&l[..3]),
                    bytes: l[3].len() as u64,
                    records: 1,
                }]
            },
            restored: 3,
            lost_records: 1,
            quarantined_now: 1,
            corrupt_lines: 0,
            refused_records: 0,
            next_seq: 5,
            after: |_| vec![Finding::Gap { from: 4, to: 4 }],
        },
        Damage {
            name: "flipped newline between the last two lines",
            damage: |l| format!("{}{}{}x{}", l[0], l[1], l[2].trim_end(), l[3]),
            before: |l| {
                vec![Finding::BadTail {
                    offset: bytes_of(&l[..2]),
                    bytes: bytes_of(&l[2..]),
                    records: 2,
                }]
            },
            restored: 2,
            lost_records: 2,
            quarantined_now: 2,
            corrupt_lines: 0,
            refused_records: 0,
            next_seq: 5,
            after: |_| vec![Finding::Gap { from: 3, to: 4 }],
        },
        Damage {
            name: "an old line copied to the end",
            damage: |l| format!("{}{}{}{}{}", l[0], l[1], l[2], l[3], l[0]),
            before: |_| vec![Finding::DuplicateSeq { line: 5, seq: 1 }],
            restored: 4,
            lost_records: 0,
            quarantined_now: 0,
            corrupt_lines: 0,
            refused_records: 1,
            next_seq: 5,
            after: |_| vec![Finding::DuplicateSeq { line: 5, seq: 1 }],
        },
        Damage {
            name: "flipped byte in a middle line",
            damage: |l| {
                format!(
                    "{}{}{}{}",
                    l[0],
                    l[1].replacen("\"a\"", "\"q\"", 1),
                    l[2],
                    l[3]
                )
            },
            before: second_line_corrupt,
            restored: 3,
            lost_records: 1,
            quarantined_now: 0,
            corrupt_lines: 1,
            refused_records: 0,
            next_seq: 5,
            // Unchanged: the new record follows seq 4.
            after: second_line_corrupt,
        },
    ]
}

/// Every kind of damage: `--check` names it exactly and exits 1; the station keeps the bad tail
/// aside in the quarantine file, reports what it found, and never hands a spent `seq` out
/// again; `--check` afterwards shows exactly the records lost.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_damage_is_found_kept_aside_and_never_reuses_a_seq() {
    for (k, d) in damages().into_iter().enumerate() {
        let dir = ScratchDir::new("station-log");
        let fleet = homeward_tests::unique("t");
        let spec = spec(dir.path(), &fleet, "dock");
        let path = dir.path().join("dock.log");
        let t0 = script_base();
        let lines = write_log(&path, 4, t0);
        let (code, findings) = check(&path);
        assert_eq!(
            (code, findings.len()),
            (0, 0),
            "{}: a good log checks clean",
            d.name
        );
        let text = (d.damage)(&lines);
        std::fs::write(&path, &text).expect("damage");
        let (code, findings) = check(&path);
        assert_eq!(code, 1, "{}: --check exits 1", d.name);
        assert_eq!(findings, (d.before)(&lines), "{}", d.name);

        let (mut st, session) = start(&spec, None, k as u32).await;
        let s = status(&session, &st).await;
        let log = &s.log;
        for (field, got, want) in [
            ("restored", log.restored, d.restored),
            ("lost_records", log.lost_records, d.lost_records),
            ("quarantined_now", log.quarantined_now, d.quarantined_now),
            ("corrupt_lines", log.corrupt_lines, d.corrupt_lines),
            ("refused_records", log.refused_records, d.refused_records),
            ("next_seq", log.next_seq, d.next_seq),
        ] {
            assert_eq!(got, want, "{}: log.{field} in {log:?}", d.name);
        }
        let q = read_quarantine(&path).expect("quarantine");
        if d.quarantined_now > 0 {
            assert_eq!(q.entries.len(), 1, "{}", d.name);
            let kept = &q.entries[0];
            assert_eq!(kept.records, d.quarantined_now);
            assert!(
                text.ends_with(&kept.text),
                "{}: the tail is kept byte for byte",
                d.name
            );
        } else {
            assert!(
                !quarantine_path(&path).exists(),
                "{}: nothing to keep aside",
                d.name
            );
        }

        // One more event: robot b arrives; it gets the next seq, never a spent one.
        let events = EventFeed::events(&session, &st).await;
        let mut b = FakeAgent::new(&session, &st.fleet, "b", 0.0012).await;
        b.at(t0 + 100.0, FAR).await;
        b.at(t0 + 101.0, IN).await;
        let got = events
            .first("b's arrival", |r| r.event.robot() == "b")
            .await;
        assert_eq!(got.seq, d.next_seq, "{}", d.name);
        st.proc.kill();
        let (code, findings) = check(&path);
        let want = (d.after)(&lines);
        assert_eq!(findings, want, "{}: after one more event", d.name);
        assert_eq!(code, i32::from(!want.is_empty()), "{}", d.name);
    }
}

/// SIGKILL in the middle of bursts (two robots flipping in and out as fast as the test can
/// publish: arrivals, departures and overlaps), restarted each time: the log stays gapless with
/// no repeated `seq`, every event published on the feed is in it unchanged, and it checks
/// clean.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_during_bursts_loses_and_repeats_nothing() {
    use rand::{Rng as _, SeedableRng as _};
    let dir = ScratchDir::new("station-log");
    let fleet = homeward_tests::unique("t");
    let spec = spec(dir.path(), &fleet, "dock");
    let path: PathBuf = dir.path().join("dock.log");
    let mut rng = rand::rngs::StdRng::seed_from_u64(13);
    let t0 = script_base();
    let mut t = t0;
    let mut published: Vec<LogRecord> = Vec::new();
    for round in 0..6u32 {
        let (mut st, session) = start(&spec, None, round).await;
        let events = EventFeed::events(&session, &st).await;
        let mut a = FakeAgent::new(&session, &st.fleet, "a", 0.0012).await;
        let mut b = FakeAgent::new(&session, &st.fleet, "b", 0.0012).await;
        a.incarnation = u64::from(round) + 1;
        b.incarnation = u64::from(round) + 1;
        let steps: u32 = 200;
        for i in 0..steps {
            t += 1.0;
            a.at(t, if i % 2 == 0 { IN } else { FAR }).await;
            b.at(t + 0.5, if i % 3 == 0 { IN } else { FAR }).await;
        }
        // Killed at a random moment while it is still working through the burst.
        let kill_at: usize = rng.gen_range(10..150);
        let mut this_round = Vec::new();
        while this_round.len() < kill_at {
            this_round.extend(events.until("the burst's events", |_| true).await);
        }
        st.proc.kill();
        published.extend(this_round);
        published.extend(events.drain());
        drop(session);
    }
    let text = std::fs::read_to_string(&path).expect("log");
    let records: Vec<LogRecord> = text
        .lines()
        .map(|l| decode_line(l).expect("every line a record with its checksum"))
        .collect();
    let n = records.len() as u64;
    assert!(n > 100, "bursts made events: {n}");
    assert_eq!(
        seqs(&records),
        (1..=n).collect::<Vec<_>>(),
        "gapless, no repeat"
    );
    assert!(!published.is_empty());
    for r in &published {
        assert!(
            records.contains(r),
            "published event {r:?} is not in the log"
        );
    }
    let (code, findings) = check(&path);
    assert_eq!((code, findings), (0, vec![]));
}

/// Mounts a tmpfs of `size` at `dir` (needs root), unmounted on drop.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(dir: PathBuf, size: &str) -> Self {
        std::fs::create_dir_all(&dir).expect("mount point");
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&dir)
            .status()
            .is_ok_and(|s| s.success());
        assert!(
            ok,
            "mounting a tmpfs at {} failed: this test needs root",
            dir.display()
        );
        Self(dir)
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

/// Fills the file system of `path` with it until a write fails.
fn fill(path: &Path) {
    use std::io::Write as _;
    let mut f = std::fs::File::create(path).expect("filler");
    let chunk = vec![0u8; 1024];
    while f.write_all(&chunk).and_then(|()| f.sync_data()).is_ok() {}
}

/// A full disk: events that cannot be logged are held (not published, status says so), a
/// half-written line is cut back, and once space is free the held events are logged and
/// published in order; after a restart the log holds every published event and checks clean.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_holds_events_and_leaves_no_half_line() {
    let dir = ScratchDir::new("station-log");
    let mnt = Tmpfs::mount(dir.path().join("mnt"), "64k");
    let fleet = homeward_tests::unique("t");
    let spec = spec(&mnt.0, &fleet, "dock");
    let path = mnt.0.join("dock.log");
    let (mut st, session) = start(&spec, None, 0).await;
    let events = EventFeed::events(&session, &st).await;
    let statuses = StatusFeed::status(&session, &st).await;
    let t0 = script_base();
    let mut a = FakeAgent::new(&session, &st.fleet, "a", 0.0012).await;
    a.at(t0, FAR).await;
    a.at(t0 + 1.0, IN).await;
    events.until("the first arrival", |r| r.seq == 1).await;

    fill(&mnt.0.join("filler"));
    // In and out until the disk refuses a record.
    let mut t = t0 + 1.0;
    let mut sent = 0;
    let full = loop {
        t += 10.0;
        a.at(t, if sent % 2 == 0 { FAR } else { IN }).await;
        sent += 1;
        let s = statuses.next().await;
        if !s.log.writable {
            break s;
        }
        assert!(sent < 200, "the disk never filled: {:?}", s.log);
    };
    let log = &full.log;
    assert!(log.pending >= 1, "{log:?}");
    assert!(log.write_errors >= 1, "{log:?}");
    assert!(
        log.last_error.as_ref().is_some_and(|e| e.contains("disk")),
        "{log:?}"
    );
    let pending = log.pending as u64;
    let logged_seq = log.next_seq - 1;
    // Nothing past the last logged record was published.
    let seen: Vec<u64> = seqs(&events.drain());
    assert!(
        seen.iter().all(|s| *s <= logged_seq),
        "{seen:?} vs {logged_seq}"
    );
    // The file holds only whole records: the failed write was cut back.
    let (code, findings) = check(&path);
    assert_eq!((code, findings), (0, vec![]), "no half line");

    std::fs::remove_file(mnt.0.join("filler")).expect("free space");
    let last = logged_seq + pending;
    let held = events.until("the held events", |r| r.seq == last).await;
    let got: Vec<u64> = seqs(&held);
    assert_eq!(
        got.iter()
            .rev()
            .take(pending as usize)
            .rev()
            .copied()
            .collect::<Vec<_>>(),
        (logged_seq + 1..=last).collect::<Vec<_>>(),
        "held events published in order once logged"
    );
    wait_for("the log to be writable again", || async {
        let s = statuses.next().await;
        (s.log.writable && s.log.pending == 0).then_some(())
    })
    .await;
    st.proc.kill();

    let records = st.log_records();
    assert_eq!(seqs(&records), (1..=last).collect::<Vec<_>>());
    for r in held {
        assert!(records.contains(&r), "published {r:?} missing from the log");
    }
    let (code, findings) = check(&path);
    assert_eq!((code, findings), (0, vec![]));
    let (_st, session) = start(&spec, None, 1).await;
    let s = status(&session, &_st).await;
    assert_eq!(s.log.restored, last);
    assert_eq!(s.log.lost_records, 0);
}
