//! Reading a log back: every line verified, the sequence checked, each finding named.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::line::{decode_line, LineProblem};
use super::{LogError, LogRecord};

/// Something wrong with a log, as [`read_log`] and `homeward-station log --check` report it.
/// Lines are numbered from 1, offsets are bytes from the start of the file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Finding {
    /// A complete line that is not a good record, with good records after it: left in place
    /// and skipped (the records it held show as a [`Finding::Gap`]).
    CorruptLine {
        line: u64,
        offset: u64,
        bytes: u64,
        problem: String,
    },
    /// A good record whose `seq` was already accepted (a copied line): refused.
    DuplicateSeq { line: u64, seq: u64 },
    /// A good record whose `seq` is below the last accepted one: refused.
    OutOfOrder { line: u64, seq: u64, after: u64 },
    /// Sequence numbers `from..=to` are missing: records lost (to damage or to a quarantine).
    Gap { from: u64, to: u64 },
    /// Bytes after the last good line (a torn write or damaged last lines), holding about
    /// `records` records; the station moves them to the quarantine file when it opens the log.
    BadTail {
        offset: u64,
        bytes: u64,
        records: u64,
    },
}

impl Finding {
    /// How many records this finding says were lost.
    pub fn lost_records(&self) -> u64 {
        match self {
            Finding::Gap { from, to } => to - from + 1,
            Finding::BadTail { records, .. } => *records,
            _ => 0,
        }
    }
}

impl std::fmt::Display for Finding {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Finding::CorruptLine {
                line,
                offset,
                bytes,
                problem,
            } => write!(
                f,
                "line {line} (offset {offset}, {bytes} bytes): corrupt ({problem}), skipped"
            ),
            Finding::DuplicateSeq { line, seq } => {
                write!(f, "line {line}: seq {seq} appears again, refused")
            }
            Finding::OutOfOrder { line, seq, after } => {
                write!(f, "line {line}: seq {seq} after seq {after}, refused")
            }
            Finding::Gap { from, to } if from == to => write!(f, "seq {from} is missing"),
            Finding::Gap { from, to } => {
                write!(
                    f,
                    "seq {from}..={to} are missing ({} records)",
                    to - from + 1
                )
            }
            Finding::BadTail {
                offset,
                bytes,
                records,
            } => write!(
                f,
                "{bytes} bytes after the last good line (offset {offset}), about {records} \
                 record(s): torn or damaged"
            ),
        }
    }
}

/// The bytes after the last good line.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Tail {
    /// Where they start (= [`Recovered::good_len`]).
    pub offset: u64,
    /// The bytes themselves.
    pub bytes: Vec<u8>,
    /// About how many records they held (at least 1).
    pub records: u64,
}

/// What [`read_log`] found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recovered {
    /// Every accepted record, in file order, `seq` strictly increasing.
    pub records: Vec<LogRecord>,
    /// Everything wrong, in file order (gaps where they are noticed).
    pub findings: Vec<Finding>,
    /// Byte offset just past the last good line: where appends continue.
    pub good_len: u64,
    /// The bad tail, if any.
    pub tail: Option<Tail>,
    /// The highest `seq` any line holds or the tail implies: the next record gets more.
    pub high_water: u64,
}

impl Recovered {
    /// Records lost: missing sequence numbers plus the records of a bad tail.
    pub fn lost_records(&self) -> u64 {
        self.findings.iter().map(Finding::lost_records).sum()
    }

    /// Corrupt lines left in place between good ones.
    pub fn corrupt_lines(&self) -> u64 {
        self.count(|f| matches!(f, Finding::CorruptLine { .. }))
    }

    /// Good records refused for a repeated or backward `seq`.
    pub fn refused_records(&self) -> u64 {
        self.count(|f| matches!(f, Finding::DuplicateSeq { .. } | Finding::OutOfOrder { .. }))
    }

    /// Bytes of the bad tail.
    pub fn torn_tail_bytes(&self) -> u64 {
        self.tail.as_ref().map_or(0, |t| t.bytes.len() as u64)
    }

    fn count(&self, pred: impl Fn(&Finding) -> bool) -> u64 {
        self.findings.iter().filter(|f| pred(f)).count() as u64
    }
}

/// About how many records `bytes` held: the most of the markers each record carries once
/// (its opening, its station field, its checksum), so one damaged marker does not hide a
/// record; at least 1.
pub fn records_in(bytes: &[u8]) -> u64 {
    let count = |needle: &[u8]| bytes.windows(needle.len()).filter(|w| *w == needle).count();
    [
        count(b"{\"seq\":"),
        count(b",\"station\":"),
        count(b",\"crc32\":\""),
    ]
    .into_iter()
    .max()
    .unwrap_or(0)
    .max(1) as u64
}

/// The state of the scan between lines.
#[derive(Default)]
struct Scan {
    out: Recovered,
    /// Lines since the last good one: (line number, offset, length, problem).
    pending_bad: Vec<(u64, u64, u64, String)>,
    last_seq: u64,
}

impl Scan {
    fn good(&mut self, line_no: u64, end: u64, rec: LogRecord) {
        // Bad lines followed by a good one stay in place: report them.
        for (line, offset, bytes, problem) in self.pending_bad.drain(..) {
            self.out.findings.push(Finding::CorruptLine {
                line,
                offset,
                bytes,
                problem,
            });
        }
        self.out.good_len = end;
        self.out.high_water = self.out.high_water.max(rec.seq);
        if rec.seq <= self.last_seq {
            let dup = self
                .out
                .records
                .binary_search_by_key(&rec.seq, |r| r.seq)
                .is_ok();
            self.out.findings.push(if dup {
                Finding::DuplicateSeq {
                    line: line_no,
                    seq: rec.seq,
                }
            } else {
                Finding::OutOfOrder {
                    line: line_no,
                    seq: rec.seq,
                    after: self.last_seq,
                }
            });
            return;
        }
        if rec.seq > self.last_seq + 1 {
            self.out.findings.push(Finding::Gap {
                from: self.last_seq + 1,
                to: rec.seq - 1,
            });
        }
        self.last_seq = rec.seq;
        self.out.records.push(rec);
    }
}

fn problem(buf: &[u8]) -> Result<LogRecord, String> {
    let Some(text) = buf.strip_suffix(b"\n") else {
        return Err("no newline: torn write".into());
    };
    let text = std::str::from_utf8(text).map_err(|_| "not UTF-8".to_owned())?;
    decode_line(text).map_err(|p| match p {
        LineProblem::NoChecksum => "no checksum".to_owned(),
        LineProblem::ChecksumMismatch => "checksum mismatch".to_owned(),
        LineProblem::NotARecord(e) => format!("not a record: {e}"),
    })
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
    let mut scan = Scan::default();
    let (mut offset, mut line_no) = (0u64, 0u64);
    let mut buf = Vec::new();
    loop {
        buf.clear();
        let n = reader.read_until(b'\n', &mut buf).map_err(read_err)?;
        if n == 0 {
            break;
        }
        line_no += 1;
        let start = offset;
        offset += n as u64;
        match problem(&buf) {
            Ok(rec) => scan.good(line_no, offset, rec),
            Err(p) => scan.pending_bad.push((line_no, start, n as u64, p)),
        }
    }
    let mut out = scan.out;
    if offset > out.good_len {
        // Everything after the last good line: re-read it whole for the quarantine.
        let all = std::fs::read(path).map_err(read_err)?;
        let bytes = all
            .get(out.good_len as usize..)
            .map(<[u8]>::to_vec)
            .unwrap_or_default();
        let records = records_in(&bytes);
        out.findings.push(Finding::BadTail {
            offset: out.good_len,
            bytes: bytes.len() as u64,
            records,
        });
        out.high_water += records;
        out.tail = Some(Tail {
            offset: out.good_len,
            bytes,
            records,
        });
    }
    Ok(out)
}
