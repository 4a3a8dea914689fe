//! # homeward-common
//!
//! The sans-IO core of Homeward: battery models, control barrier functions, the safety-filter
//! QP, coordination of arrival times, station capacity, and the wire messages. No async
//! runtime, no sockets, no clocks: every function takes the time and state it needs.
//!
//! Equation numbers such as (5.31) are those of H. Fouad's thesis *Control Barrier Functions
//! for Energy Sufficiency in Mobile Robot Systems*.

pub mod access;
pub mod agent;
pub mod battery;
pub mod capacity;
pub mod cbf;
pub mod check;
pub mod estimator;
pub mod filter;
pub mod homing;
pub mod ids;
pub mod keys;
pub mod limits;
pub mod linear;
pub mod occupancy;
pub mod path;
pub mod peers;
pub mod power;
pub mod site;
pub mod unicycle;
pub mod wire;

/// A point or vector in the plane, metres or metres per second.
pub type Vec2 = nalgebra::Vector2<f64>;
