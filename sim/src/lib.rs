//! # homeward-sim
//!
//! Homeward's lab, kept out of the robot's binary: the simulated robot that speaks the robot
//! I/O keys like a real robot stack ([`robot`]), the FW1 fleet simulator and the FW2 maze
//! campaign, their plots, and (in the `homeward-sim` binary) the local swarm demo.
//!
//! The simulation modules are deterministic: time advances by the caller's `dt`, randomness
//! comes from seeded generators, so the same seed gives bit-identical runs.
//!
//! * [`drive`]: Appendix A's differential-drive robot with motor dynamics and a two-capacitor
//!   battery drained by its motor currents (A.1)–(A.7), and the Figure A.1 study.
//! * [`plant`]: bodies (single integrator, unicycle (5.44)), true batteries, the dock.
//! * [`mission`]: the missions of section 5.7 and their first QP (5.49)/(5.53).
//! * [`linear_fleet`]: chapter 4's fleet (linear battery, charging in place), §4.5.1.
//! * [`gossip`]: delayed, lossy exchange of arrival estimates.
//! * [`launch`]: child processes and loopback ports, shared by the demo and the test harness.
//! * [`scenario`]: every parameter of a fleet, and the built-in scenarios.
//! * [`fleet`]: the lockstep runner of one scenario and seed.
//! * [`campaign`]: scenarios × seeds, outputs and summaries.
//! * [`maze`]: 30 m × 30 m occupancy-grid worlds (corridors, rooms, cave) from fixed seeds.
//! * [`planner`]: A* with line-of-sight shortening, and the homing planner over what is known.
//! * [`explore`]: lidar sensing into a knowledge grid, and a frontier exploration mission.
//! * [`exploration`]: one FW2 run in a maze: explore, re-plan home, return, swap, repeat.
//! * [`maze_campaign`]: ES-CBF against the threshold baseline over mazes × seeds (§6.7).
//! * [`plots`]: the campaigns' SVG figures.
//! * [`pool`]: the worker threads the campaigns run their jobs on.
//! * [`robot`]: one simulated robot behind the robot I/O keys (telemetry, nominal, command).

pub mod battery_campaign;
pub mod campaign;
pub mod demo_report;
pub mod drive;
pub mod exploration;
pub mod explore;
pub mod fleet;
pub mod gossip;
pub mod launch;
pub mod linear_fleet;
pub mod maze;
pub mod maze_campaign;
pub mod mission;
mod passable;
pub mod planner;
pub mod plant;
pub mod plots;
pub mod pool;
pub mod robot;
pub mod scenario;
