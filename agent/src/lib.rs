//! # homeward-agent
//!
//! The per-robot daemon: runs the core's agent step ([`homeward_common::agent`]) at the control
//! rate, gossips the arrival estimate over Zenoh, keeps the peer table
//! ([`homeward_common::peers`]), bridges the robot's JSON I/O or drives the embedded simulated
//! robot (`--sim`), and publishes a JSON status. The binary is a thin `main` over [`cli`].

pub mod cli;
pub mod config;
pub mod daemon;
pub mod path_mode;
pub mod sim;
pub mod status;
