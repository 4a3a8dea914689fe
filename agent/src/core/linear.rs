//! Chapter 4 (`mode = "linear"`) inside the agent's core: the [`LinearAgent`] step on each
//! accepted telemetry sample (its `voltage` read as the charge `E`), `E_min` integrated from
//! its `η`, and the estimate gossiped with `t_a` = `T_L` (4.12) and the linear model.
//!
//! The robot charges in place: there is no dock and no `Hold` command. Inside the region the
//! agent's command keeps it there (`h_s` with `β_l`) until `h_ov` ejects it near `E_max`.

use std::time::Instant;

use homeward_common::agent::PeerView;
use homeward_common::capacity::LinearCapacity;
use homeward_common::filter::Resolution;
use homeward_common::ids::RobotId;
use homeward_common::linear::{Choice, LinearAgent, LinearInput, LinearOutput, LinearParams};
use homeward_common::wire::{CommandMode, Estimate, Phase, Telemetry};
use homeward_common::Vec2;

use super::voltage::Decision;
use crate::status::LinearView;

/// The state the last step used and what it decided.
#[derive(Debug, Clone)]
pub struct LinearLast {
    /// s (fleet), the telemetry stamp the step answered.
    pub stamp: f64,
    pub position: Vec2,
    /// V, the measured charge `E`.
    pub energy: f64,
    /// V, the `E_min` the step started from (what `t_l` is computed with).
    pub e_min: f64,
    /// s, `T_L` (4.12) at `stamp`.
    pub t_l: f64,
    pub out: Option<LinearOutput>,
    pub command: Vec2,
    pub mode: CommandMode,
}

/// The capacity of the robots in view (4.32): ourselves and every peer in the view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearFleet {
    pub robots: usize,
    /// s, `δ_t,cr` (4.32) for that many robots.
    pub delta_t_cr: f64,
}

/// Chapter 4's part of the agent.
#[derive(Debug)]
pub struct LinearMode {
    agent: LinearAgent,
    params: LinearParams,
    e_min: f64,
    phase: Phase,
    last: Option<LinearLast>,
    /// s (fleet), a first step's `dt` and the most a step may integrate.
    first_dt: f64,
    max_dt: f64,
    /// Entries into the region, and departures from it.
    pub arrivals: u64,
    pub charges: u64,
    pub fallbacks: u64,
    pub step_errors: u64,
    pub fleet: Option<LinearFleet>,
}

fn fell_back(r: Resolution) -> bool {
    matches!(r, Resolution::Fallback { .. })
}

impl LinearMode {
    pub fn new(agent: LinearAgent, initial_e_min: f64, first_dt: f64, max_dt: f64) -> Self {
        let params = *agent.params();
        Self {
            agent,
            params,
            e_min: initial_e_min,
            phase: Phase::Mission,
            last: None,
            first_dt,
            max_dt,
            arrivals: 0,
            charges: 0,
            fallbacks: 0,
            step_errors: 0,
            fleet: None,
        }
    }

    pub fn params(&self) -> &LinearParams {
        &self.params
    }

    pub fn last(&self) -> Option<&LinearLast> {
        self.last.as_ref()
    }

    /// V, the current `E_min` (after the last step's `η`).
    pub fn e_min(&self) -> f64 {
        self.e_min
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The status's `linear` object, after the first step.
    pub fn view(&self) -> Option<LinearView> {
        let l = self.last.as_ref()?;
        let b = &self.params.battery;
        let o = l.out.as_ref();
        let (choice, peer, h_choice) = match o.map(|o| &o.choice) {
            Some(Choice::Pair { peer, h }) => (Some("pair"), Some(peer.clone()), Some(*h)),
            Some(Choice::LowerBound { h }) => (Some("lower_bound"), None, Some(*h)),
            Some(Choice::Pass { peer, h }) => (Some("pass"), Some(peer.clone()), Some(*h)),
            None => (None, None, None),
        };
        Some(LinearView {
            stamp: l.stamp,
            inside: self.params.station.contains(l.position),
            e_max: b.e_max(),
            e_lb: b.e_lb(),
            h_s: o.map(|o| o.h_s),
            h_ov: o.map(|o| o.h_ov),
            beta: o.map(|o| o.beta),
            margin: o.map(|o| o.margin),
            yielded: o.map(|o| o.yielded),
            choice: choice.map(str::to_owned),
            peer,
            h_choice,
            motion: o.map(|o| o.motion),
            schedule: o.map(|o| o.schedule),
        })
    }

    /// Records the capacity of `robots` in view (ourselves included).
    fn note_fleet(&mut self, robots: usize) {
        let n = u64::try_from(robots).unwrap_or(u64::MAX);
        if let Ok(c) = LinearCapacity::new(self.params.battery, n) {
            self.fleet = Some(LinearFleet {
                robots,
                delta_t_cr: c.delta_t_cr(),
            });
        }
    }

    /// One step on an accepted sample `t` (its `voltage` is `E`; the gate made sure it has
    /// one) with the mission's `u_nom` and the peers in view (`T_L` aged to now, a recent
    /// arrival as `t_arrived − now`).
    pub fn step(&mut self, t: &Telemetry, u_nom: Vec2, peers: &[PeerView<'_>]) -> Decision {
        let position = Vec2::new(t.position[0], t.position[1]);
        let dt = self.last.as_ref().map_or(self.first_dt, |l| {
            (t.stamp - l.stamp).clamp(1e-6, self.max_dt)
        });
        let energy = t
            .voltage
            .or(self.last.as_ref().map(|l| l.energy))
            .unwrap_or(self.params.battery.e_lb());
        self.note_fleet(peers.len() + 1);
        let e_min = self.e_min;
        let t0 = Instant::now();
        let result = self.agent.step(&LinearInput {
            position,
            energy,
            e_min,
            peers,
            u_nom,
            dt,
        });
        let step_us = t0.elapsed().as_secs_f64() * 1e6;
        let inside = self.params.station.contains(position);
        let (command, mode, out) = match result {
            Ok(out) => {
                let mode = if fell_back(out.motion) || fell_back(out.schedule) {
                    self.fallbacks += 1;
                    CommandMode::FallbackReturn
                } else if out.motion == Resolution::PassedThrough {
                    CommandMode::Passed
                } else {
                    CommandMode::Filtered
                };
                self.e_min = out.e_min;
                (out.u, mode, Some(out))
            }
            Err(e) => {
                self.step_errors += 1;
                if homeward_transport::logging::worth_logging(self.step_errors) {
                    tracing::error!(error = %e, count = self.step_errors, inside, "linear step refused its input; straight return (or out)");
                }
                (
                    self.fallback(position, inside),
                    CommandMode::FallbackReturn,
                    None,
                )
            }
        };
        self.phase_change(inside, energy);
        self.last = Some(LinearLast {
            stamp: t.stamp,
            position,
            energy,
            e_min,
            t_l: self.params.battery.arrival_time(energy, e_min),
            out,
            command,
            mode,
        });
        Decision {
            command,
            mode,
            step_us,
        }
    }

    /// The command when the step fails: outside, the straight return at `u_max`; inside
    /// (at the centre, where `ln D` is undefined), out along `+x`.
    fn fallback(&self, position: Vec2, inside: bool) -> Vec2 {
        let p = &self.params;
        let speed = p.u_max.unwrap_or_else(|| p.holding_speed(p.station.radius));
        if !inside {
            return p.station.straight_return(position, speed);
        }
        let out = p.station.straight_return(position, speed);
        if out.norm() > 0.0 {
            -out
        } else {
            Vec2::new(speed, 0.0)
        }
    }

    fn phase_change(&mut self, inside: bool, energy: f64) {
        let phase = if inside {
            Phase::Charging
        } else {
            Phase::Mission
        };
        if phase == self.phase {
            return;
        }
        match phase {
            Phase::Charging => self.arrivals += 1,
            _ => self.charges += 1,
        }
        tracing::info!(from = ?self.phase, to = ?phase, e = energy, e_min = self.e_min, "phase change");
        self.phase = phase;
    }

    /// The estimate as of the last step: `voltage` = `E`, `v_m` = the `E_min` it started
    /// from, `t_a` = `T_L` (4.12) of both, the linear model: peers can check it.
    pub fn estimate(&self, robot: &RobotId, incarnation: u64, seq: u64) -> Option<Estimate> {
        let l = self.last.as_ref()?;
        Some(Estimate {
            robot: robot.clone(),
            seq,
            incarnation,
            stamp: l.stamp.max(0.0),
            position: [l.position.x, l.position.y],
            voltage: l.energy,
            v_m: l.e_min,
            t_a: l.t_l,
            phase: self.phase,
            discharge: self.params.battery.into(),
        })
    }
}
