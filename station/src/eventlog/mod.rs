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
//!   across restarts and is never handed out twice.
//! * `station` — the station that logged it.
//! * `wall` — s since the Unix epoch (UTC), wall-clock time of logging (the event's own `t` is
//!   on the fleet clock).
//! * `event` — the [`OccupancyEvent`], tagged by `kind`.
//! * `crc32` — always the last field: CRC-32 (IEEE), 8 lowercase hex digits, of the line's bytes
//!   up to (not including) `,"crc32":`, followed by `}`. In other words the checksum covers
//!   exactly the JSON object the record would be without its `crc32` field.
//!
//! # Crash and damage
//!
//! * A record is written with one `write_all` of the whole line followed by `sync_data`; an
//!   event is published only after both returned. After a crash the file holds every record
//!   whose append returned, plus at most a torn line at the end.
//! * A failed write or sync (a full disk) is cut back to the last good offset before anything
//!   else is appended, so a half line never swallows the next record.
//! * [`EventLog::open`] verifies every line ([`read_log`]): a bad *tail* (everything after the
//!   last good line) is moved to the quarantine file `<log>.quarantine`
//!   ([`quarantine`]) and cut off; a bad line *between* good ones stays in place, skipped and
//!   reported; a good record repeating or going back in `seq` is refused. Every lost record
//!   shows as a gap in `seq` ([`Finding::Gap`]).
//! * The next `seq` is above everything the log or its quarantine ever held, so a number is
//!   never reused for a different event.
//! * The log is locked (`flock`) while open: a second station on the same file is refused.

mod csv;
mod line;
pub mod quarantine;
mod recover;

use std::fs::{File, OpenOptions};
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use homeward_common::occupancy::OccupancyEvent;
use serde::{Deserialize, Serialize};

pub use csv::{csv_row, CSV_HEADER};
pub use line::{decode_line, encode_line, LineProblem};
pub use quarantine::{quarantine_path, read_quarantine, QuarantineEntry, Quarantined};
pub use recover::{read_log, records_in, Finding, Recovered, Tail};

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
    /// Another process holds the log open.
    #[error(
        "the event log `{path}` is locked by another process (a second station on the same file?)"
    )]
    Locked { path: PathBuf },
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

/// s since the Unix epoch, now.
fn wall_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Makes `path`'s directory entry durable (a new file survives a power cut); best effort.
fn sync_dir(path: &Path) {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
}

/// What [`EventLog::open`] found and did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Opened {
    /// The log as read, before the tail was cut.
    pub recovered: Recovered,
    /// The quarantine file as read before opening.
    pub quarantined: Quarantined,
    /// The tail moved to the quarantine file by this open, if any.
    pub moved: Option<QuarantineEntry>,
}

/// The open, append-only log.
#[derive(Debug)]
pub struct EventLog {
    path: PathBuf,
    file: File,
    next_seq: u64,
    /// Bytes of good records: where the next record starts.
    good_len: u64,
    /// A write or sync failed since the last cut back to `good_len`.
    dirty: bool,
    station: String,
}

impl EventLog {
    /// Opens (or creates) the log at `path`, locks it, reads it back, moves a bad tail to the
    /// quarantine file, and returns the log ready to append, its sequence above every number
    /// the log and its quarantine hold.
    pub fn open(path: &Path, station: &str) -> Result<(Self, Opened), LogError> {
        let open_err = |source| LogError::Open {
            path: path.to_owned(),
            source,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(open_err)?;
        }
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(open_err)?;
        file.try_lock().map_err(|e| match e {
            std::fs::TryLockError::WouldBlock => LogError::Locked {
                path: path.to_owned(),
            },
            std::fs::TryLockError::Error(source) => LogError::Open {
                path: path.to_owned(),
                source,
            },
        })?;
        let recovered = read_log(path)?;
        let quarantined = read_quarantine(path)?;
        let mut moved = None;
        if let Some(tail) = &recovered.tail {
            let after = recovered.high_water - tail.records;
            let entry = QuarantineEntry::new(tail, after, wall_now());
            // Kept aside durably first, cut second: a crash in between quarantines it again.
            quarantine::append_quarantine(path, &entry)?;
            let write_err = |source| LogError::Write {
                path: path.to_owned(),
                source,
            };
            file.set_len(recovered.good_len).map_err(write_err)?;
            file.sync_all().map_err(write_err)?;
            moved = Some(entry);
        }
        file.seek(SeekFrom::Start(recovered.good_len))
            .map_err(|source| LogError::Write {
                path: path.to_owned(),
                source,
            })?;
        sync_dir(path);
        let next_seq = recovered
            .high_water
            .max(quarantined.high_water())
            .saturating_add(1);
        let log = Self {
            path: path.to_owned(),
            file,
            next_seq,
            good_len: recovered.good_len,
            dirty: false,
            station: station.to_owned(),
        };
        Ok((
            log,
            Opened {
                recovered,
                quarantined,
                moved,
            },
        ))
    }

    /// The sequence number the next record will get.
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }

    /// The log's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn write_err(&self, source: std::io::Error) -> LogError {
        LogError::Write {
            path: self.path.clone(),
            source,
        }
    }

    /// Cuts the file back to the last good record after a failed write or sync.
    fn cut_back(&mut self) -> Result<(), LogError> {
        self.file
            .set_len(self.good_len)
            .map_err(|e| self.write_err(e))?;
        self.file
            .seek(SeekFrom::Start(self.good_len))
            .map_err(|e| self.write_err(e))?;
        self.file.sync_data().map_err(|e| self.write_err(e))?;
        self.dirty = false;
        Ok(())
    }

    /// Appends `event` and fsyncs; returns the record and its encoded line (newline included)
    /// once both are durable. On error nothing of it stays in the file (it is cut back now or
    /// before the next append) and its sequence number is not consumed.
    pub fn append(&mut self, event: OccupancyEvent) -> Result<(LogRecord, String), LogError> {
        if self.dirty {
            self.cut_back()?;
        }
        let record = LogRecord {
            seq: self.next_seq,
            station: self.station.clone(),
            wall: wall_now(),
            event,
        };
        let line = encode_line(&record)?;
        let written = self
            .file
            .write_all(line.as_bytes())
            .and_then(|()| self.file.sync_data());
        if let Err(e) = written {
            self.dirty = true;
            // Best effort now; if it fails too, the next append cuts back first.
            let _ = self.cut_back();
            return Err(self.write_err(e));
        }
        self.good_len += line.len() as u64;
        self.next_seq += 1;
        Ok((record, line))
    }
}

#[cfg(test)]
mod tests;
