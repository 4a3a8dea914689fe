//! Deterministic simulation: robot and battery plants, missions, worlds and campaigns.
//!
//! No clocks, no sockets: time advances by the caller's `dt`, randomness comes from seeded
//! generators, so the same seed gives bit-identical runs.
//!
//! * [`plant`]: bodies (single integrator, unicycle (5.44)), true batteries, the dock.
//! * [`mission`]: the missions of section 5.7 and their first QP (5.49)/(5.53).
//! * [`gossip`]: delayed, lossy exchange of arrival estimates.
//! * [`scenario`]: every parameter of a fleet, and the built-in scenarios.
//! * [`fleet`]: the lockstep runner of one scenario and seed.
//! * [`campaign`]: scenarios × seeds, outputs and summaries.

pub mod campaign;
pub mod fleet;
pub mod gossip;
pub mod mission;
pub mod plant;
pub mod scenario;
