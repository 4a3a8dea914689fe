//! Why an estimate was refused.

use crate::wire::WireError;

/// Why an estimate was refused. [`Reject::as_str`] is the counter name in the status feed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Reject {
    /// Not a postcard estimate (truncated, garbage, bad varint, bad UTF-8, ...).
    Malformed,
    /// Another schema version.
    Version,
    /// A complete estimate followed by extra bytes.
    TrailingBytes,
    /// A NaN or infinite number.
    NonFinite,
    /// A finite but impossible value (negative voltage, discharge model out of range, ...).
    Invalid,
    /// The robot id is not a valid id.
    BadId,
    /// The robot id in the payload differs from the `<robot>` chunk of the key.
    KeyMismatch,
    /// Another process claims our own robot id.
    OwnRobotId,
    /// The robot is not in the configured list of fleet members.
    UnknownRobot,
    /// Same incarnation, sequence number and content as the last accepted estimate (a replay).
    DuplicateSeq,
    /// Same incarnation, and a lower sequence number or an earlier stamp.
    OutOfOrder,
    /// Same incarnation, a sequence number further ahead than the peer can have published
    /// since its last accepted estimate.
    SeqJump,
    /// Same incarnation and sequence number as the last accepted estimate, other content:
    /// two sources speak as one incarnation.
    SeqConflict,
    /// A second incarnation of a live robot: a duplicate robot id.
    IncarnationConflict,
    /// Stamped too far in the future.
    FromFuture,
    /// Already older than the staleness age when it arrived.
    TooOld,
    /// A robot the table has no room for (`max_robots` others, none displaceable).
    TableFull,
    /// An estimate of the other battery model (exponential against linear): its numbers
    /// mean something else, so it is never mixed into the arrival table.
    OtherModel,
}

impl Reject {
    /// Every reason, in counter order.
    pub const ALL: [Reject; 18] = [
        Reject::Malformed,
        Reject::Version,
        Reject::TrailingBytes,
        Reject::NonFinite,
        Reject::Invalid,
        Reject::BadId,
        Reject::KeyMismatch,
        Reject::OwnRobotId,
        Reject::UnknownRobot,
        Reject::DuplicateSeq,
        Reject::OutOfOrder,
        Reject::SeqJump,
        Reject::SeqConflict,
        Reject::IncarnationConflict,
        Reject::FromFuture,
        Reject::TooOld,
        Reject::TableFull,
        Reject::OtherModel,
    ];

    /// The snake_case counter name.
    pub fn as_str(self) -> &'static str {
        match self {
            Reject::Malformed => "malformed",
            Reject::Version => "version",
            Reject::TrailingBytes => "trailing_bytes",
            Reject::NonFinite => "non_finite",
            Reject::Invalid => "invalid",
            Reject::BadId => "bad_id",
            Reject::KeyMismatch => "key_mismatch",
            Reject::OwnRobotId => "own_robot_id",
            Reject::UnknownRobot => "unknown_robot",
            Reject::DuplicateSeq => "duplicate_seq",
            Reject::OutOfOrder => "out_of_order",
            Reject::SeqJump => "seq_jump",
            Reject::SeqConflict => "seq_conflict",
            Reject::IncarnationConflict => "incarnation_conflict",
            Reject::FromFuture => "from_future",
            Reject::TooOld => "too_old",
            Reject::TableFull => "table_full",
            Reject::OtherModel => "other_model",
        }
    }

    pub(super) fn index(self) -> usize {
        self as usize
    }
}

impl std::fmt::Display for Reject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl From<&WireError> for Reject {
    fn from(e: &WireError) -> Self {
        match e {
            WireError::Version { .. } => Reject::Version,
            WireError::TrailingBytes { .. } => Reject::TrailingBytes,
            WireError::Malformed(_) => Reject::Malformed,
            WireError::NonFinite { .. } => Reject::NonFinite,
            WireError::Invalid { .. } => Reject::Invalid,
            WireError::Id(_) => Reject::BadId,
        }
    }
}
