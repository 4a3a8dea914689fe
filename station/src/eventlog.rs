//! The station's durable event log: an append-only file of JSON lines, one per
//! [`OccupancyEvent`], each fsync'ed before the event is published.
//!
//! # Line format
//!
//! ```text
//! {"seq":7,"station":"dock-1","wall":1765690000.25,"event":{"kind":"arrival",…},"crc32":"1a2b3c4d"}
//! ```
//!
//! * `seq` — sequence number, 1 for the first event ever logged, +1 per event; it continues
//!   across restarts.
//! * `station` — the station that logged it.
//! * `wall` — s since the Unix epoch (UTC), wall-clock time of logging (the event's own `t` is
//!   on the fleet clock).
//! * `event` — the [`OccupancyEvent`], tagged by `kind`.
//! * `crc32` — always the last field: CRC-32 (IEEE), 8 lowercase hex digits, of the line's bytes
//!   up to (not including) `,"crc32":`, followed by `}`. In other words the checksum covers
//!   exactly the JSON object the record would be without its `crc32` field.
//!
//! # Crash safety
//!
//! A record is written with one `write_all` of the whole line followed by `sync_data`, so after
//! a crash the file holds every record whose append returned, plus at most one torn line at the
//! end. [`EventLog::open`] reads the file back, verifies every line's checksum, and truncates a
//! torn or corrupt tail (everything after the last good line) so that new records never follow
//! garbage. A corrupt line *between* good lines (disk damage, a hand edit) is skipped and
//! counted, never silently trusted.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use homeward_common::occupancy::OccupancyEvent;
use serde::{Deserialize, Serialize};

/// Why the event log could not be opened, read or written.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file (or its directory) could not be opened or created.
    #[error("cannot open the event log `{path}`: {source}; check the path and its permissions")]
    Open {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Reading the existing file back failed.
    #[error("cannot read the event log `{path}`: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Appending or syncing a record failed: the event was not made durable.
    #[error("cannot append to the event log `{path}`: {source}; is the disk full?")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// An event could not be serialised (cannot happen for well-formed events).
    #[error("cannot serialise an event: {0}")]
    Serialise(#[from] serde_json::Error),
}

/// One logged event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogRecord {
    /// Sequence number, from 1, continuing across restarts.
    pub seq: u64,
    /// The station that logged the event.
    pub station: String,
    /// s since the Unix epoch, when the record was written.
    pub wall: f64,
    /// The event.
    pub event: OccupancyEvent,
}

/// The parsed form of a line, `crc32` included (serde ignores nothing: unknown fields refused).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Line {
    seq: u64,
    station: String,
    wall: f64,
    event: OccupancyEvent,
    #[allow(dead_code)]
    crc32: String,
}

const CRC_PREFIX: &str = ",\"crc32\":\"";
/// `,"crc32":"` + 8 hex digits + `"}`.
const CRC_SUFFIX_LEN: usize = CRC_PREFIX.len() + 8 + 2;

/// Serialises `record` as one log line, newline included.
pub fn encode_line(record: &LogRecord) -> Result<String, serde_json::Error> {
    let body = serde_json::to_string(record)?;
    let crc = crc32fast::hash(body.as_bytes());
    // `body` is a JSON object: replace its closing brace by the checksum field and close again.
    let open = &body[..body.len().saturating_sub(1)];
    Ok(format!("{open}{CRC_PREFIX}{crc:08x}\"}}\n"))
}

/// Why a line was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LineProblem {
    /// No `crc32` field at the end, or not 8 hex digits.
    NoChecksum,
    /// The checksum does not match the bytes.
    ChecksumMismatch,
    /// The checksum matches but the JSON is not a record.
    NotARecord(String),
}

/// Parses and verifies one line (without its newline).
pub fn decode_line(line: &str) -> Result<LogRecord, LineProblem> {
    if line.len() < CRC_SUFFIX_LEN + 2 || !line.ends_with("\"}") {
        return Err(LineProblem::NoChecksum);
    }
    let split = line.len() - CRC_SUFFIX_LEN;
    let (open, suffix) = (
        line.get(..split).ok_or(LineProblem::NoChecksum)?,
        line.get(split..).ok_or(LineProblem::NoChecksum)?,
    );
    let hex = suffix
        .strip_prefix(CRC_PREFIX)
        .and_then(|s| s.strip_suffix("\"}"))
        .ok_or(LineProblem::NoChecksum)?;
    let want = u32::from_str_radix(hex, 16).map_err(|_| LineProblem::NoChecksum)?;
    let mut hasher = crc32fast::Hasher::new();
    hasher.update(open.as_bytes());
    hasher.update(b"}");
    if hasher.finalize() != want {
        return Err(LineProblem::ChecksumMismatch);
    }
    let l: Line = serde_json::from_str(line).map_err(|e| LineProblem::NotARecord(e.to_string()))?;
    Ok(LogRecord {
        seq: l.seq,
        station: l.station,
        wall: l.wall,
        event: l.event,
    })
}

/// What [`read_log`] found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recovered {
    /// Every good record, in file order.
    pub records: Vec<LogRecord>,
    /// Bad lines followed by good ones (skipped).
    pub corrupt_lines: u64,
    /// Bytes after the last good line (a torn or corrupt tail).
    pub torn_tail_bytes: u64,
    /// Byte offset just past the last good line: where appends continue.
    pub good_len: u64,
}

/// Reads a log without modifying it. A missing file reads as empty.
pub fn read_log(path: &Path) -> Result<Recovered, LogError> {
    let file = match File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Recovered::default()),
        Err(source) => {
            return Err(LogError::Open {
                path: path.to_owned(),
                source,
            })
        }
    };
    let read_err = |source| LogError::Read {
        path: path.to_owned(),
        source,
    };
    let mut reader = BufReader::new(file);
    let mut out = Recovered::default();
    let mut offset = 0u64;
    let mut bad_since_good = 0u64;
    let mut buf = Vec::new();
    loop {
        buf.clear();
        let n = reader.read_until(b'\n', &mut buf).map_err(read_err)?;
        if n == 0 {
            break;
        }
        offset += n as u64;
        let complete = buf.last() == Some(&b'\n');
        let good = complete
            && std::str::from_utf8(&buf[..buf.len() - 1])
                .ok()
                .map(decode_line)
                .is_some_and(|r| match r {
                    Ok(rec) => {
                        out.records.push(rec);
                        true
                    }
                    Err(_) => false,
                });
        if good {
            out.corrupt_lines += bad_since_good;
            bad_since_good = 0;
            out.good_len = offset;
        } else {
            bad_since_good += 1;
        }
    }
    out.torn_tail_bytes = offset - out.good_len;
    Ok(out)
}

/// The open, append-only log.
#[derive(Debug)]
pub struct EventLog {
    path: PathBuf,
    file: File,
    next_seq: u64,
    station: String,
}

impl EventLog {
    /// Opens (or creates) the log at `path`, reads it back, truncates a torn tail, and returns
    /// the log ready to append (its sequence continuing after the highest logged one) with what
    /// was recovered.
    pub fn open(path: &Path, station: &str) -> Result<(Self, Recovered), LogError> {
        let open_err = |source| LogError::Open {
            path: path.to_owned(),
            source,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(open_err)?;
        }
        let recovered = read_log(path)?;
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(open_err)?;
        let write_err = |source| LogError::Write {
            path: path.to_owned(),
            source,
        };
        if recovered.torn_tail_bytes > 0 {
            file.set_len(recovered.good_len).map_err(write_err)?;
            file.sync_all().map_err(write_err)?;
        }
        file.seek(SeekFrom::End(0)).map_err(write_err)?;
        // Make the file's directory entry durable too (a new file survives a power cut).
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            if let Ok(d) = File::open(dir) {
                let _ = d.sync_all();
            }
        }
        let next_seq = recovered
            .records
            .iter()
            .map(|r| r.seq)
            .max()
            .map_or(1, |s| s.saturating_add(1));
        Ok((
            Self {
                path: path.to_owned(),
                file,
                next_seq,
                station: station.to_owned(),
            },
            recovered,
        ))
    }

    /// The sequence number the next record will get.
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }

    /// Appends `event` and fsyncs; returns the record and its encoded line (newline included)
    /// once both are durable. On error the sequence number is not consumed.
    pub fn append(&mut self, event: OccupancyEvent) -> Result<(LogRecord, String), LogError> {
        let wall = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        let record = LogRecord {
            seq: self.next_seq,
            station: self.station.clone(),
            wall,
            event,
        };
        let line = encode_line(&record)?;
        let write_err = |source| LogError::Write {
            path: self.path.clone(),
            source,
        };
        self.file.write_all(line.as_bytes()).map_err(write_err)?;
        self.file.sync_data().map_err(write_err)?;
        self.next_seq += 1;
        Ok((record, line))
    }
}

/// The CSV header of [`csv_row`].
pub const CSV_HEADER: &str =
    "seq,station,wall,kind,t,robot,cycle,separation,error,first_cycle,time_inside,lost,waited,inside";

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

/// One CSV row (no newline) for `record`; empty cells for fields its kind lacks. `inside` is
/// the robots already inside, separated by `;`.
pub fn csv_row(record: &LogRecord) -> String {
    let opt = |x: Option<f64>| x.map(|v| v.to_string()).unwrap_or_default();
    let (kind, t, robot) = match &record.event {
        OccupancyEvent::Arrival { t, robot, .. } => ("arrival", *t, robot),
        OccupancyEvent::Departure { t, robot, .. } => ("departure", *t, robot),
        OccupancyEvent::Overlap { t, robot, .. } => ("overlap", *t, robot),
        OccupancyEvent::Queueing { t, robot, .. } => ("queueing", *t, robot),
    };
    let (mut cycle, mut sep, mut err, mut first) = (String::new(), None, None, String::new());
    let (mut time_inside, mut lost, mut waited, mut inside) = (None, String::new(), None, "");
    let joined;
    match &record.event {
        OccupancyEvent::Arrival {
            cycle: c,
            separation,
            ..
        } => {
            cycle = c.to_string();
            if let Some(s) = separation {
                sep = Some(s.separation);
                err = Some(s.error);
                first = s.first_cycle.to_string();
            }
        }
        OccupancyEvent::Departure {
            time_inside: ti,
            lost: l,
            ..
        } => {
            time_inside = Some(*ti);
            lost = l.to_string();
        }
        OccupancyEvent::Overlap { inside: i, .. } => {
            joined = i.join(";");
            inside = &joined;
        }
        OccupancyEvent::Queueing {
            waited: w,
            inside: i,
            ..
        } => {
            waited = Some(*w);
            joined = i.join(";");
            inside = &joined;
        }
    }
    [
        record.seq.to_string(),
        csv_field(&record.station),
        record.wall.to_string(),
        kind.to_owned(),
        t.to_string(),
        csv_field(robot),
        cycle,
        opt(sep),
        opt(err),
        first,
        opt(time_inside),
        lost,
        opt(waited),
        csv_field(inside),
    ]
    .join(",")
}

#[cfg(test)]
mod tests {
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
        let (mut log, rec) = EventLog::open(&path, "s1").expect("opens");
        assert!(rec.records.is_empty());
        assert_eq!(log.next_seq(), 1);
        let (r1, _) = log.append(arrival(1.0, "a")).expect("append");
        let (r2, _) = log.append(overlap(2.0)).expect("append");
        assert_eq!((r1.seq, r2.seq), (1, 2));
        drop(log);
        let (mut log, rec) = EventLog::open(&path, "s1").expect("reopens");
        assert_eq!(rec.records, vec![r1, r2]);
        assert_eq!((rec.corrupt_lines, rec.torn_tail_bytes), (0, 0));
        assert_eq!(log.next_seq(), 3);
        let (r3, _) = log.append(arrival(3.0, "b")).expect("append");
        assert_eq!(r3.seq, 3);
        let all = read_log(&path).expect("reads");
        assert_eq!(
            all.records.iter().map(|r| r.seq).collect::<Vec<_>>(),
            [1, 2, 3]
        );
    }

    #[test]
    fn log_torn_tail_is_ignored_and_truncated() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("station.log");
        let (mut log, _) = EventLog::open(&path, "s1").expect("opens");
        log.append(arrival(1.0, "a")).expect("append");
        let (_, line) = log.append(arrival(2.0, "b")).expect("append");
        drop(log);
        // A crash in the middle of the third append: half a line, no newline.
        let good_len = std::fs::metadata(&path).expect("stat").len();
        let torn = &line[..line.len() / 2];
        let mut f = OpenOptions::new().append(true).open(&path).expect("open");
        f.write_all(torn.as_bytes()).expect("write");
        drop(f);
        let rec = read_log(&path).expect("reads");
        assert_eq!(rec.records.len(), 2);
        assert_eq!(rec.torn_tail_bytes, torn.len() as u64);
        let (mut log, rec) = EventLog::open(&path, "s1").expect("reopens");
        assert_eq!(rec.records.len(), 2);
        assert_eq!(std::fs::metadata(&path).expect("stat").len(), good_len);
        let (r, _) = log.append(overlap(3.0)).expect("append");
        assert_eq!(r.seq, 3);
        let all = read_log(&path).expect("reads");
        assert_eq!(all.records.len(), 3);
        assert_eq!(all.torn_tail_bytes, 0);
    }

    #[test]
    fn log_complete_but_corrupt_last_line_is_dropped() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("station.log");
        let (mut log, _) = EventLog::open(&path, "s1").expect("opens");
        let (_, l1) = log.append(arrival(1.0, "a")).expect("append");
        let (_, l2) = log.append(arrival(2.0, "b")).expect("append");
        drop(log);
        // Damage the first line's payload and add a garbage line at the end.
        let damaged = l1.replacen("\"a\"", "\"z\"", 1);
        std::fs::write(&path, format!("{damaged}{l2}garbage}}\n")).expect("write");
        let rec = read_log(&path).expect("reads");
        assert_eq!(rec.records.len(), 1);
        assert_eq!(rec.records[0].seq, 2);
        assert_eq!(rec.corrupt_lines, 1);
        assert_eq!(rec.torn_tail_bytes, "garbage}\n".len() as u64);
        let (log, _) = EventLog::open(&path, "s1").expect("reopens");
        assert_eq!(log.next_seq(), 3);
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
}
