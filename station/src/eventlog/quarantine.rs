//! The quarantine file beside a log (`<log>.quarantine`): where a bad tail goes instead of
//! being deleted, one JSON line per move, so that what was cut can still be read and the
//! sequence numbers it held are never handed out again.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::recover::Tail;
use super::LogError;

/// One quarantined tail.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuarantineEntry {
    /// s since the Unix epoch, when it was moved.
    pub wall: f64,
    /// Byte offset in the log where the tail started.
    pub offset: u64,
    /// The highest `seq` in the log before the tail.
    pub after_seq: u64,
    /// About how many records the tail held: `seq` up to `after_seq + records` are spent.
    pub records: u64,
    /// The tail as text (invalid UTF-8 replaced), for reading.
    pub text: String,
    /// The tail's exact bytes, lowercase hex.
    pub hex: String,
}

impl QuarantineEntry {
    /// The entry for `tail`, cut after `after_seq`.
    pub fn new(tail: &Tail, after_seq: u64, wall: f64) -> Self {
        Self {
            wall,
            offset: tail.offset,
            after_seq,
            records: tail.records,
            text: String::from_utf8_lossy(&tail.bytes).into_owned(),
            hex: tail.bytes.iter().map(|b| format!("{b:02x}")).collect(),
        }
    }

    /// The highest sequence number this entry spends.
    pub fn high_water(&self) -> u64 {
        self.after_seq.saturating_add(self.records)
    }
}

/// `<log>.quarantine`.
pub fn quarantine_path(log: &Path) -> PathBuf {
    let mut name = log.as_os_str().to_owned();
    name.push(".quarantine");
    PathBuf::from(name)
}

/// What a quarantine file holds: its entries and how many of its lines could not be read.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Quarantined {
    pub entries: Vec<QuarantineEntry>,
    pub unreadable_lines: u64,
}

impl Quarantined {
    /// The highest sequence number spent by any entry (0 with none).
    pub fn high_water(&self) -> u64 {
        self.entries
            .iter()
            .map(QuarantineEntry::high_water)
            .max()
            .unwrap_or(0)
    }
}

/// Reads the quarantine file of `log` (missing: empty).
pub fn read_quarantine(log: &Path) -> Result<Quarantined, LogError> {
    let path = quarantine_path(log);
    let file = match File::open(&path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Quarantined::default()),
        Err(source) => return Err(LogError::Open { path, source }),
    };
    let mut out = Quarantined::default();
    for line in BufReader::new(file).split(b'\n') {
        let line = line.map_err(|source| LogError::Read {
            path: path.clone(),
            source,
        })?;
        match serde_json::from_slice::<QuarantineEntry>(&line) {
            Ok(e) => out.entries.push(e),
            Err(_) => out.unreadable_lines += 1,
        }
    }
    Ok(out)
}

/// Appends `entry` to the quarantine file of `log` and makes it durable (file and directory).
pub fn append_quarantine(log: &Path, entry: &QuarantineEntry) -> Result<(), LogError> {
    let path = quarantine_path(log);
    let write_err = |source| LogError::Write {
        path: path.clone(),
        source,
    };
    let mut line = serde_json::to_string(entry)?;
    line.push('\n');
    let mut f = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .map_err(|source| LogError::Open {
            path: path.clone(),
            source,
        })?;
    f.write_all(line.as_bytes()).map_err(write_err)?;
    f.sync_all().map_err(write_err)?;
    super::sync_dir(&path);
    Ok(())
}
