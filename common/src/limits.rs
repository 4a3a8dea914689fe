//! The largest payload each class of key may carry. Every receiver refuses a larger sample
//! before decoding it (and counts it), so that a sender cannot make a receiver parse or hold
//! more than an honest message needs. Zenoh's own bound (`zenoh.max_message_bytes`, 1 MiB by
//! default) caps what a link reassembles at all; these bounds are per key, far below it.
//!
//! Each bound leaves room over the largest valid message of its class (tested below): ids of
//! [`MAX_ID_LEN`](crate::ids::MAX_ID_LEN) bytes, every float at full precision, a path of
//! [`MAX_PATH_WAYPOINTS`](crate::wire::MAX_PATH_WAYPOINTS) waypoints.

/// A class of keys with one payload bound.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum PayloadClass {
    /// `agent/<r>/estimate`: postcard, about 100 bytes.
    Estimate,
    /// `robot/<r>/telemetry`, `robot/<r>/nominal`, `robot/<r>/command`: small JSON objects.
    RobotIo,
    /// `robot/<r>/path`: JSON, up to 1024 waypoints.
    Path,
    /// `station/<s>/capacity` query selectors (`?robots=…;delta_t=…`).
    CapacityQuery,
    /// `agent/<r>/status`, `station/<s>/status`: JSON, one line per peer or robot known.
    Status,
}

impl PayloadClass {
    /// Every class.
    pub const ALL: [PayloadClass; 5] = [
        PayloadClass::Estimate,
        PayloadClass::RobotIo,
        PayloadClass::Path,
        PayloadClass::CapacityQuery,
        PayloadClass::Status,
    ];

    /// Bytes, the largest payload (or selector) of this class a receiver accepts.
    pub const fn max_bytes(self) -> usize {
        match self {
            PayloadClass::Estimate => 512,
            PayloadClass::RobotIo => 4 * 1024,
            PayloadClass::Path => 128 * 1024,
            PayloadClass::CapacityQuery => 1024,
            PayloadClass::Status => 512 * 1024,
        }
    }

    /// The name in status feeds and docs.
    pub const fn as_str(self) -> &'static str {
        match self {
            PayloadClass::Estimate => "estimate",
            PayloadClass::RobotIo => "robot_io",
            PayloadClass::Path => "path",
            PayloadClass::CapacityQuery => "capacity_query",
            PayloadClass::Status => "status",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ids::{RobotId, MAX_ID_LEN};
    use crate::wire::{
        self, Command, CommandMode, Discharge, Estimate, Nominal, PathMsg, Phase, Telemetry,
        MAX_PATH_WAYPOINTS,
    };

    /// A float that prints with as many digits as JSON output takes.
    const LONG: f64 = -123_456.789_012_345_67;

    #[test]
    fn the_largest_estimate_fits_twice() {
        let e = Estimate {
            robot: RobotId::new("r".repeat(MAX_ID_LEN)).expect("id"),
            seq: u64::MAX,
            incarnation: u64::MAX,
            stamp: LONG,
            position: [LONG, LONG],
            voltage: LONG,
            v_m: LONG,
            t_a: LONG,
            phase: Phase::Returning,
            discharge: Discharge {
                v0: LONG,
                k_b: LONG,
                k_e: LONG,
                v_lb: LONG,
            }
            .into(),
        };
        let n = wire::encode(&e).len();
        assert!(2 * n <= PayloadClass::Estimate.max_bytes(), "{n} bytes");
    }

    #[test]
    fn the_largest_robot_io_fits_four_times() {
        let telemetry = Telemetry {
            stamp: LONG,
            position: [LONG, LONG],
            heading: Some(LONG),
            voltage: Some(LONG),
            energy: Some(LONG),
            power: Some(LONG),
        };
        let nominal = Nominal {
            stamp: LONG,
            u: [LONG, LONG],
        };
        let command = Command {
            stamp: LONG,
            telemetry_stamp: Some(LONG),
            valid_until: LONG,
            u: [LONG, LONG],
            v: Some(LONG),
            omega: Some(LONG),
            mode: CommandMode::FallbackReturn,
        };
        for n in [
            serde_json::to_vec_pretty(&telemetry).expect("json").len(),
            serde_json::to_vec_pretty(&nominal).expect("json").len(),
            serde_json::to_vec_pretty(&command).expect("json").len(),
        ] {
            assert!(4 * n <= PayloadClass::RobotIo.max_bytes(), "{n} bytes");
        }
    }

    #[test]
    fn the_largest_path_fits() {
        let p = PathMsg {
            stamp: LONG,
            waypoints: vec![[LONG, LONG]; MAX_PATH_WAYPOINTS],
        };
        let n = serde_json::to_vec_pretty(&p).expect("json").len();
        assert!(n <= PayloadClass::Path.max_bytes(), "{n} bytes");
    }
}
