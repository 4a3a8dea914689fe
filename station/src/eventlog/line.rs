//! One line of the log: a JSON record closed by its CRC-32.

use homeward_common::occupancy::OccupancyEvent;
use serde::Deserialize;

use super::LogRecord;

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

pub(super) const CRC_PREFIX: &str = ",\"crc32\":\"";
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
