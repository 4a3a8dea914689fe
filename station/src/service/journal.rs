//! The station's events on their way to the feed: appended to the durable log first, held in
//! order while the disk refuses them, and handed out for publication only once fsync'ed.

use std::collections::VecDeque;

use homeward_common::occupancy::OccupancyEvent;
use homeward_transport::logging::worth_logging;

use super::status::LogStatus;
use crate::eventlog::{EventLog, LogError, LogRecord, Opened};

/// Events the journal holds while the log cannot be written: about 10 000 (a few hours of a
/// busy station's events); beyond it the oldest are dropped and counted.
pub const MAX_PENDING: usize = 10_000;

/// The log, the events waiting for it, and its health.
#[derive(Debug)]
pub struct Journal {
    log: EventLog,
    pending: VecDeque<OccupancyEvent>,
    status: LogStatus,
    failures: u64,
}

impl Journal {
    /// Wraps an opened log; `opened` is what opening found (for the status).
    pub fn new(log: EventLog, opened: &Opened) -> Self {
        let r = &opened.recovered;
        let status = LogStatus {
            path: log.path().display().to_string(),
            next_seq: log.next_seq(),
            writable: true,
            restored: r.records.len() as u64,
            corrupt_lines: r.corrupt_lines(),
            refused_records: r.refused_records(),
            lost_records: r.lost_records(),
            quarantined_now: opened.moved.as_ref().map_or(0, |m| m.records),
            torn_tail_bytes: r.torn_tail_bytes(),
            quarantine_entries: opened.quarantined.entries.len() as u64
                + u64::from(opened.moved.is_some()),
            ..LogStatus::default()
        };
        Self {
            log,
            pending: VecDeque::new(),
            status,
            failures: 0,
        }
    }

    /// Queues `events` behind any still waiting for the disk.
    pub fn push(&mut self, events: impl IntoIterator<Item = OccupancyEvent>) {
        for e in events {
            if self.pending.len() >= MAX_PENDING {
                self.pending.pop_front();
                self.status.dropped += 1;
            }
            self.pending.push_back(e);
        }
        self.status.pending = self.pending.len();
    }

    /// Appends waiting events in order until one fails; returns the durable records with their
    /// lines, oldest first, for publication.
    pub fn flush(&mut self) -> Vec<(LogRecord, String)> {
        let mut durable = Vec::new();
        while let Some(event) = self.pending.front() {
            match self.log.append(event.clone()) {
                Ok(done) => {
                    self.pending.pop_front();
                    self.status.logged += 1;
                    if !self.status.writable {
                        tracing::warn!(
                            path = %self.status.path,
                            pending = self.pending.len(),
                            "event log writable again; publishing the held events"
                        );
                    }
                    self.status.writable = true;
                    self.status.last_error = None;
                    durable.push(done);
                }
                Err(e) => {
                    self.fail(&e);
                    break;
                }
            }
        }
        self.status.pending = self.pending.len();
        self.status.next_seq = self.log.next_seq();
        durable
    }

    fn fail(&mut self, e: &LogError) {
        self.failures += 1;
        self.status.write_errors += 1;
        self.status.writable = false;
        self.status.last_error = Some(e.to_string());
        if worth_logging(self.failures) {
            tracing::error!(
                failures = self.failures,
                pending = self.pending.len(),
                "events NOT published, they could not be logged (held and retried): {e}"
            );
        }
    }

    /// The log's health for the status feed.
    pub fn status(&self) -> &LogStatus {
        &self.status
    }
}
