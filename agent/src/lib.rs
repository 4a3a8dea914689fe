//! # homeward-agent
//!
//! The per-robot daemon. Between the robot's mission controller and its motors it runs the
//! core's agent step ([`homeward_common::agent`]) on every telemetry sample, answers with a
//! command that expires, gossips the arrival estimate over Zenoh, keeps the peer table
//! ([`homeward_common::peers`]) and publishes a JSON status.
//!
//! * [`core`]: the I/O-free state machine (robot input checks, FW1 and FW2, status).
//! * [`daemon`]: the Zenoh shell and the loop, generic over its port and clock.
//! * [`config`], [`cli`], [`status`]: configuration, flags, the status feed's types.
//!
//! It has no simulator in it: a simulated robot (`homeward-sim robot`) is another process on
//! the same robot I/O keys as a real robot stack.

pub mod cli;
pub mod config;
pub mod core;
pub mod daemon;
pub mod status;
