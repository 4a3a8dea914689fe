use std::io::Write as _;

use super::*;
use homeward_common::occupancy::Separation;

fn arrival(t: f64, robot: &str) -> OccupancyEvent {
    OccupancyEvent::Arrival {
        t,
        robot: robot.into(),
        cycle: 1,
        separation: Some(Separation {
            t,
            earlier: "x".into(),
            later: robot.into(),
            separation: 10.5,
            error: -0.25,
            first_cycle: true,
        }),
    }
}

fn overlap(t: f64) -> OccupancyEvent {
    OccupancyEvent::Overlap {
        t,
        robot: "b".into(),
        inside: vec!["a".into(), "c,d".into()],
    }
}

/// A log with `n` arrivals; returns its path (in `dir`) and the lines written.
fn log_with(dir: &Path, n: usize) -> (PathBuf, Vec<String>) {
    let path = dir.join("station.log");
    let (mut log, _) = EventLog::open(&path, "s1").expect("opens");
    let lines = (0..n)
        .map(|i| log.append(arrival(i as f64, "a")).expect("append").1)
        .collect();
    (path, lines)
}

fn seqs(r: &Recovered) -> Vec<u64> {
    r.records.iter().map(|r| r.seq).collect()
}

#[test]
fn line_round_trip_and_checksum() {
    let rec = LogRecord {
        seq: 3,
        station: "s1".into(),
        wall: 1.5,
        event: arrival(0.1 + 0.2, "r1"),
    };
    let line = encode_line(&rec).expect("encodes");
    assert!(line.ends_with("\"}\n"));
    let v: serde_json::Value = serde_json::from_str(&line).expect("valid JSON");
    assert_eq!(v["seq"], 3);
    assert_eq!(v["event"]["kind"], "arrival");
    let back = decode_line(line.trim_end()).expect("decodes");
    assert_eq!(back, rec);
    // One flipped character anywhere is detected.
    let tampered = line.trim_end().replacen("r1", "r2", 1);
    assert_eq!(decode_line(&tampered), Err(LineProblem::ChecksumMismatch));
    assert_eq!(decode_line("{}"), Err(LineProblem::NoChecksum));
    assert_eq!(
        decode_line(&line[..line.len() - 5]),
        Err(LineProblem::NoChecksum)
    );
}

#[test]
fn log_reopen_continues_the_sequence() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("sub/station.log");
    let (mut log, opened) = EventLog::open(&path, "s1").expect("opens");
    assert!(opened.recovered.records.is_empty());
    assert_eq!(log.next_seq(), 1);
    let (r1, _) = log.append(arrival(1.0, "a")).expect("append");
    let (r2, _) = log.append(overlap(2.0)).expect("append");
    assert_eq!((r1.seq, r2.seq), (1, 2));
    drop(log);
    let (mut log, opened) = EventLog::open(&path, "s1").expect("reopens");
    assert_eq!(opened.recovered.records, vec![r1, r2]);
    assert!(opened.recovered.findings.is_empty());
    assert_eq!(opened.moved, None);
    assert_eq!(log.next_seq(), 3);
    let (r3, _) = log.append(arrival(3.0, "b")).expect("append");
    assert_eq!(r3.seq, 3);
    assert_eq!(seqs(&read_log(&path).expect("reads")), [1, 2, 3]);
    assert!(!quarantine_path(&path).exists(), "nothing to quarantine");
}

#[test]
fn a_second_open_of_the_same_log_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("station.log");
    let (_log, _) = EventLog::open(&path, "s1").expect("opens");
    let e = EventLog::open(&path, "s2").expect_err("locked");
    assert!(matches!(e, LogError::Locked { .. }), "{e}");
}

/// A crash in the middle of an append: the half line is kept aside, not deleted, and its
/// `seq` is not handed out again, not even after a second restart with nothing appended.
#[test]
fn a_torn_tail_is_quarantined_and_its_seq_never_reused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (path, lines) = log_with(dir.path(), 3);
    let good_len: usize = lines[..2].iter().map(String::len).sum();
    let torn = &lines[2][..lines[2].len() / 2];
    let file = std::fs::File::options()
        .write(true)
        .open(&path)
        .expect("open");
    file.set_len(good_len as u64 + torn.len() as u64)
        .expect("tear");
    drop(file);

    let rec = read_log(&path).expect("reads");
    assert_eq!(seqs(&rec), [1, 2]);
    assert_eq!(
        rec.findings,
        [Finding::BadTail {
            offset: good_len as u64,
            bytes: torn.len() as u64,
            records: 1
        }]
    );
    assert_eq!((rec.high_water, rec.lost_records()), (3, 1));

    let (log, opened) = EventLog::open(&path, "s1").expect("reopens");
    let moved = opened.moved.expect("moved");
    assert_eq!(
        (moved.after_seq, moved.records, moved.offset),
        (2, 1, good_len as u64)
    );
    assert_eq!(moved.text, torn);
    assert_eq!(
        std::fs::metadata(&path).expect("stat").len(),
        good_len as u64
    );
    assert_eq!(log.next_seq(), 4, "seq 3 is spent");
    drop(log);
    // Reopened with nothing appended: the quarantine still holds seq 3.
    let (mut log, opened) = EventLog::open(&path, "s1").expect("reopens");
    assert_eq!(opened.moved, None);
    assert_eq!(opened.quarantined.entries.len(), 1);
    assert_eq!(log.next_seq(), 4);
    let (r, _) = log.append(overlap(3.0)).expect("append");
    assert_eq!(r.seq, 4);
    let all = read_log(&path).expect("reads");
    assert_eq!(seqs(&all), [1, 2, 4]);
    assert_eq!(all.findings, [Finding::Gap { from: 3, to: 3 }]);
}

/// A flipped byte in the complete last line: quarantined with its seq spent.
#[test]
fn a_flipped_byte_in_the_last_line_is_quarantined() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (path, lines) = log_with(dir.path(), 3);
    let damaged = lines[2].replacen("\"a\"", "\"q\"", 1);
    std::fs::write(&path, format!("{}{}{damaged}", lines[0], lines[1])).expect("write");
    let (mut log, opened) = EventLog::open(&path, "s1").expect("opens");
    assert_eq!(seqs(&opened.recovered), [1, 2]);
    assert_eq!(
        opened.moved.as_ref().map(|m| m.text.as_str()),
        Some(damaged.as_str())
    );
    assert_eq!(log.append(overlap(9.0)).expect("append").0.seq, 4);
}

/// A flipped newline merges two lines: two records lost, counted as two.
#[test]
fn a_flipped_newline_loses_two_records_and_says_so() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (path, lines) = log_with(dir.path(), 5);
    // In the middle: lines 2 and 3 merge; 4 and 5 are good.
    let merged = format!("{}x{}", lines[1].trim_end(), lines[2]);
    std::fs::write(
        &path,
        format!("{}{merged}{}{}", lines[0], lines[3], lines[4]),
    )
    .expect("write");
    let rec = read_log(&path).expect("reads");
    assert_eq!(seqs(&rec), [1, 4, 5]);
    assert!(matches!(
        rec.findings[0],
        Finding::CorruptLine { line: 2, .. }
    ));
    assert_eq!(rec.findings[1], Finding::Gap { from: 2, to: 3 });
    assert_eq!(rec.lost_records(), 2);
    assert_eq!(rec.tail, None);
    // At the end: lines 4 and 5 merge into the tail, two records.
    let merged = format!("{}x{}", lines[3].trim_end(), lines[4]);
    std::fs::write(
        &path,
        format!("{}{}{}{merged}", lines[0], lines[1], lines[2]),
    )
    .expect("write");
    let (log, opened) = EventLog::open(&path, "s1").expect("opens");
    assert_eq!(opened.recovered.lost_records(), 2);
    assert_eq!(opened.moved.as_ref().map(|m| m.records), Some(2));
    assert_eq!(log.next_seq(), 6);
}

/// A copied old line (valid checksum) and a line moved back are refused on replay.
#[test]
fn repeated_and_backward_seqs_are_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (path, lines) = log_with(dir.path(), 4);
    std::fs::write(
        &path,
        format!(
            "{}{}{}{}{}",
            lines[0], lines[2], lines[1], lines[3], lines[0]
        ),
    )
    .expect("write");
    let rec = read_log(&path).expect("reads");
    assert_eq!(seqs(&rec), [1, 3, 4]);
    assert_eq!(
        rec.findings,
        [
            Finding::Gap { from: 2, to: 2 },
            Finding::OutOfOrder {
                line: 3,
                seq: 2,
                after: 3
            },
            Finding::DuplicateSeq { line: 5, seq: 1 },
        ]
    );
    assert_eq!(rec.refused_records(), 2);
    let (log, _) = EventLog::open(&path, "s1").expect("opens");
    assert_eq!(log.next_seq(), 5);
}

#[test]
fn a_corrupt_line_between_good_ones_stays_and_is_reported() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (path, lines) = log_with(dir.path(), 3);
    let damaged = lines[0].replacen("\"a\"", "\"z\"", 1);
    std::fs::write(&path, format!("{damaged}{}{}", lines[1], lines[2])).expect("write");
    let rec = read_log(&path).expect("reads");
    assert_eq!(seqs(&rec), [2, 3]);
    assert_eq!(rec.corrupt_lines(), 1);
    assert_eq!(rec.findings[1], Finding::Gap { from: 1, to: 1 });
    let (_, opened) = EventLog::open(&path, "s1").expect("opens");
    assert_eq!(opened.moved, None, "only a tail is moved");
    assert_eq!(
        std::fs::read_to_string(&path)
            .expect("read")
            .lines()
            .count(),
        3
    );
}

#[test]
fn records_are_counted_by_their_markers() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (_, lines) = log_with(dir.path(), 2);
    assert_eq!(records_in(b"{\"se"), 1);
    assert_eq!(records_in(lines[0].as_bytes()), 1);
    let two = format!("{}{}", lines[0], lines[1]);
    assert_eq!(records_in(two.as_bytes()), 2);
    // One marker damaged: still two.
    assert_eq!(
        records_in(two.replacen("{\"seq\":", "{\"sXq\":", 1).as_bytes()),
        2
    );
}

#[test]
fn the_quarantine_keeps_the_exact_bytes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (path, _) = log_with(dir.path(), 1);
    let mut f = std::fs::File::options()
        .append(true)
        .open(&path)
        .expect("open");
    f.write_all(b"\xff\x00garbage").expect("write");
    drop(f);
    let (_, opened) = EventLog::open(&path, "s1").expect("opens");
    let moved = opened.moved.expect("moved");
    assert_eq!(moved.hex, "ff0067617262616765");
    assert_eq!(read_quarantine(&path).expect("reads").entries, [moved]);
}

#[test]
fn csv_rows_quote_and_fill() {
    let rec = LogRecord {
        seq: 1,
        station: "s".into(),
        wall: 2.0,
        event: overlap(4.0),
    };
    let row = csv_row(&rec);
    assert_eq!(row, "1,s,2,overlap,4,b,,,,,,,,\"a;c,d\"");
    assert_eq!(
        row.matches(',').count() - 1,
        CSV_HEADER.matches(',').count()
    );
    let rec = LogRecord {
        seq: 2,
        station: "s".into(),
        wall: 2.0,
        event: arrival(5.0, "r"),
    };
    assert_eq!(csv_row(&rec), "2,s,2,arrival,5,r,1,10.5,-0.25,true,,,,");
}
