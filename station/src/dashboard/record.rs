//! Recording a run for analysis: every estimate, agent status, station status and durable
//! event the station sees, as JSON messages in an MCAP file, one channel per topic with a JSON
//! Schema, so Foxglove, Lichtblick and the `mcap` readers open it.
//!
//! Topics: `/agent/<robot>/estimate`, `/agent/<robot>/status`, `/station/<station>/status`,
//! `/station/<station>/events`. `log_time` is the wall time of receipt and `publish_time` the
//! message's own stamp on the fleet clock, both in ns. Chunks are small, so a station that is
//! killed loses at most the last one; a write error (a full disk) stops the recording, counted
//! and logged once, and never the station.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The JSON Schema of each kind of message (draft 2020-12), as MCAP schema records.
pub const SCHEMAS: [(Kind, &str, &str); 4] = [
    (
        Kind::Estimate,
        "homeward.Estimate",
        include_str!("schemas/estimate.json"),
    ),
    (
        Kind::AgentStatus,
        "homeward.AgentStatus",
        include_str!("schemas/agent_status.json"),
    ),
    (
        Kind::StationStatus,
        "homeward.StationStatus",
        include_str!("schemas/station_status.json"),
    ),
    (
        Kind::Event,
        "homeward.StationEvent",
        include_str!("schemas/station_event.json"),
    ),
];

/// Uncompressed bytes per chunk: what a killed station loses at most.
const CHUNK_BYTES: u64 = 64 * 1024;

/// What a message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Kind {
    Estimate,
    AgentStatus,
    StationStatus,
    Event,
}

/// How a recording went, for the status and the closing log line.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RecordingStatus {
    pub path: String,
    /// Still writing (false after a write error).
    pub writing: bool,
    /// Messages written, by topic.
    pub messages: BTreeMap<String, u64>,
    /// Messages not written: after a write error, or a topic past the channel bound.
    pub dropped: u64,
    /// The write error that stopped the recording.
    pub error: Option<String>,
}

/// Why the recording could not start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("creating the recording `{path}`")]
    Create {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("writing the recording")]
    Mcap(#[from] mcap::McapError),
}

/// An open recording.
pub struct Recorder {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    schemas: BTreeMap<Kind, u16>,
    channels: BTreeMap<String, (u16, u32)>,
    max_channels: usize,
    status: RecordingStatus,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("status", &self.status)
            .finish_non_exhaustive()
    }
}

impl Recorder {
    /// Creates (truncates) `path` and writes the schemas. `max_channels` bounds the topics
    /// (robot ids come from the network).
    pub fn create(path: &Path, max_channels: usize) -> Result<Self, RecordError> {
        let file = File::create(path).map_err(|source| RecordError::Create {
            path: path.to_owned(),
            source,
        })?;
        let mut writer = mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(Some(CHUNK_BYTES))
            .profile("")
            .create(BufWriter::new(file))?;
        let mut schemas = BTreeMap::new();
        for (kind, name, text) in SCHEMAS {
            schemas.insert(
                kind,
                writer.add_schema(name, "jsonschema", text.as_bytes())?,
            );
        }
        Ok(Self {
            writer: Some(writer),
            schemas,
            channels: BTreeMap::new(),
            max_channels,
            status: RecordingStatus {
                path: path.display().to_string(),
                writing: true,
                ..RecordingStatus::default()
            },
        })
    }

    /// Appends one JSON message on `topic`; `wall` and `stamp` in s.
    pub fn write(&mut self, kind: Kind, topic: &str, json: &[u8], wall: f64, stamp: f64) {
        let Some(writer) = self.writer.as_mut() else {
            self.status.dropped += 1;
            return;
        };
        let full = self.channels.len() >= self.max_channels;
        let result = (|| -> Result<bool, mcap::McapError> {
            let (channel, seq) = match self.channels.get_mut(topic) {
                Some((id, seq)) => {
                    *seq = seq.wrapping_add(1);
                    (*id, *seq)
                }
                None if full => return Ok(false),
                None => {
                    let schema = self.schemas[&kind];
                    let id = writer.add_channel(schema, topic, "json", &BTreeMap::new())?;
                    self.channels.insert(topic.to_owned(), (id, 0));
                    (id, 0)
                }
            };
            let header = mcap::records::MessageHeader {
                channel_id: channel,
                sequence: seq,
                log_time: nanos(wall),
                publish_time: nanos(stamp),
            };
            writer.write_to_known_channel(&header, json)?;
            Ok(true)
        })();
        match result {
            Ok(true) => *self.status.messages.entry(topic.to_owned()).or_default() += 1,
            Ok(false) => self.status.dropped += 1,
            Err(e) => self.fail(e),
        }
    }

    fn fail(&mut self, e: mcap::McapError) {
        tracing::error!(path = %self.status.path, "recording stopped: {e}");
        self.status.writing = false;
        self.status.error = Some(e.to_string());
        self.status.dropped += 1;
        self.writer = None;
    }

    pub fn status(&self) -> &RecordingStatus {
        &self.status
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> RecordingStatus {
        if let Some(mut w) = self.writer.take() {
            if let Err(e) = w.finish() {
                self.fail(e);
            }
        }
        self.status.writing = false;
        self.status
    }
}

/// ns for s, clamped to what the format holds.
fn nanos(s: f64) -> u64 {
    if s.is_finite() && s > 0.0 {
        (s * 1e9).min(u64::MAX as f64) as u64
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_schema_is_a_json_schema_object() {
        for (_, name, text) in SCHEMAS {
            let v: serde_json::Value = serde_json::from_str(text).expect(name);
            assert_eq!(v["type"], "object", "{name}");
            assert!(v["properties"].is_object(), "{name}");
            assert!(v["$schema"].is_string(), "{name}");
        }
    }

    #[test]
    fn a_recording_counts_its_messages_and_bounds_its_channels() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("run.mcap");
        let mut r = Recorder::create(&path, 2).expect("create");
        r.write(Kind::Event, "/station/s/events", b"{}", 1.0, 1.0);
        r.write(Kind::Event, "/station/s/events", b"{}", 2.0, 2.0);
        r.write(Kind::Estimate, "/agent/r1/estimate", b"{}", 2.0, 2.0);
        r.write(Kind::Estimate, "/agent/r2/estimate", b"{}", 2.0, 2.0);
        let st = r.finish();
        assert_eq!(st.messages["/station/s/events"], 2);
        assert_eq!(st.messages["/agent/r1/estimate"], 1);
        assert_eq!(st.dropped, 1, "the third topic is past the bound");
        let bytes = std::fs::read(&path).expect("read");
        let n = mcap::MessageStream::new(&bytes).expect("mcap").count();
        assert_eq!(n, 3);
    }
}
