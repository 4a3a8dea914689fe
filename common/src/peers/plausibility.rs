//! Plausibility of accepted estimates: a peer is evidence, not an order.
//!
//! An honest agent publishes self-consistent estimates: `t_a` is the arrival time (5.20) of
//! its own voltage, `V_m` and discharge model at `stamp`, its voltage runs down along that
//! model away from the station, and it cannot stay returning longer than a full discharge.
//! A peer that contradicts itself is quarantined; the checks only use what the peer reports,
//! so an honest peer passes whatever the rest of the fleet does.

use super::PeerTableConfig;
use crate::wire::{Estimate, Phase};

/// A rise of the voltage above the baseline by more than this fraction of `V0 − V_lb` is a
/// recharge (its charging-phase estimates were lost), not evidence.
const RECHARGE_RISE: f64 = 0.1;

/// Why a peer was quarantined. [`Suspicion::as_str`] is the counter name in the status feed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Suspicion {
    /// Its `t_a` is not the arrival time (5.20) of its own voltage, `V_m` and discharge.
    InconsistentArrival,
    /// It targets a `V_m` below its own lowest admissible voltage `V_lb`.
    VmBelowFloor,
    /// Away from the station, its voltage (hence its `T_a`) does not run down.
    NotDischarging,
    /// It stays returning longer than its own full discharge `T_a,full` (5.19) allows.
    Overdue,
    /// Two sources speak as one incarnation (same `seq`, other content).
    Contested,
    /// Out on its mission farther from the station than it could drive, at the fleet's top
    /// speed, within its own `T_a`: its position and its arrival time contradict each other.
    Unreachable,
}

impl Suspicion {
    /// Every reason, in counter order.
    pub const ALL: [Suspicion; 6] = [
        Suspicion::InconsistentArrival,
        Suspicion::VmBelowFloor,
        Suspicion::NotDischarging,
        Suspicion::Overdue,
        Suspicion::Contested,
        Suspicion::Unreachable,
    ];

    /// The snake_case counter name.
    pub fn as_str(self) -> &'static str {
        match self {
            Suspicion::InconsistentArrival => "inconsistent_arrival",
            Suspicion::VmBelowFloor => "vm_below_floor",
            Suspicion::NotDischarging => "not_discharging",
            Suspicion::Overdue => "overdue",
            Suspicion::Contested => "contested",
            Suspicion::Unreachable => "unreachable",
        }
    }

    pub(super) fn index(self) -> usize {
        self as usize
    }
}

impl std::fmt::Display for Suspicion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A peer held out of the view (it stays in the table and is still judged).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quarantine {
    /// The verdict that opened it.
    pub reason: Suspicion,
    /// s, fleet time of that verdict.
    pub since: f64,
    /// s, fleet time at which it ends; later verdicts push it back.
    pub until: f64,
    /// Offences of this robot so far, this one included (kept across restarts).
    pub offences: u32,
}

impl Quarantine {
    /// Still in force at `now`.
    pub fn is_active(&self, now: f64) -> bool {
        now < self.until
    }
}

/// s, how long offence number `offences` (from 1) keeps a peer out: doubling, capped at 16×.
pub(super) fn quarantine_length(base: f64, offences: u32) -> f64 {
    let doublings = offences.saturating_sub(1).min(4);
    base * f64::from(1u32 << doublings)
}

/// What the history checks remember of one incarnation.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Tracking {
    /// `(stamp s, V)` the voltage drop is measured from.
    baseline: Option<(f64, f64)>,
    /// s, stamp of the first estimate of the current continuous returning stretch.
    returning_since: Option<f64>,
}

/// The verdicts on an accepted estimate, updating the history. Each kind at most once.
pub(super) fn judge(
    e: &Estimate,
    track: &mut Tracking,
    cfg: &PeerTableConfig,
) -> impl Iterator<Item = Suspicion> {
    let arrival = (!arrival_consistent(e, cfg)).then_some(Suspicion::InconsistentArrival);
    let floor = (e.v_m < e.discharge.lower_bound()).then_some(Suspicion::VmBelowFloor);
    // The discharge check runs first: a detected recharge also ends a returning stretch.
    let discharging = check_discharging(e, track, cfg);
    let overdue = check_overdue(e, track, cfg);
    let unreachable = (!reachable(e, cfg)).then_some(Suspicion::Unreachable);
    [arrival, floor, discharging, overdue, unreachable]
        .into_iter()
        .flatten()
}

/// An honest peer on its mission keeps `h_s ≥ 0`, so `V − V_m ≥ Γ(D)` and its `T_a` is at least
/// the time of the straight return at its `v_r` (`Γ` bounds that drop from above); no robot of
/// the fleet returns faster than `max_speed`, so `T_a ≥ (D − δ)/max_speed`. Returning robots are
/// exempt (one short of energy races home).
fn reachable(e: &Estimate, cfg: &PeerTableConfig) -> bool {
    let Some(site) = &cfg.station else {
        return true;
    };
    if e.phase != Phase::Mission {
        return true;
    }
    let d = (e.position[0] - site.center[0]).hypot(e.position[1] - site.center[1]);
    let drive = (d - site.radius).max(0.0) / site.max_speed;
    e.t_a >= drive - cfg.t_a_tolerance
}

/// Whether a charging estimate places the robot at the station (always, when the site is not
/// configured): only then does it count as an arrival the next robot keeps `δ_t` from.
pub(super) fn at_station(e: &Estimate, cfg: &PeerTableConfig) -> bool {
    cfg.station.as_ref().is_none_or(|site| {
        let d = (e.position[0] - site.center[0]).hypot(e.position[1] - site.center[1]);
        // 1 % for rounding in the sender's distance test.
        d <= 1.01 * site.radius
    })
}

fn arrival_consistent(e: &Estimate, cfg: &PeerTableConfig) -> bool {
    let Some(expected) = e.discharge.arrival_time(e.voltage, e.v_m) else {
        return false;
    };
    // Written so that NaN fails.
    (e.t_a - expected).abs() <= cfg.t_a_tolerance + 1e-6 * e.t_a.abs()
}

fn check_discharging(
    e: &Estimate,
    track: &mut Tracking,
    cfg: &PeerTableConfig,
) -> Option<Suspicion> {
    if e.phase == Phase::Charging {
        track.baseline = None;
        return None;
    }
    let here = (e.stamp, e.voltage);
    let Some((stamp_b, v_b)) = track.baseline else {
        track.baseline = Some(here);
        return None;
    };
    let d = &e.discharge;
    if e.voltage > v_b + RECHARGE_RISE * d.span() {
        track.baseline = Some(here);
        track.returning_since = None;
        return None;
    }
    let window = e.stamp - stamp_b;
    if window < cfg.check_window {
        return None;
    }
    track.baseline = Some(here);
    let tau = d.elapsed(v_b, e.voltage);
    // A NaN τ is not enough either.
    let enough = tau >= cfg.min_discharge_ratio * window;
    (!enough).then_some(Suspicion::NotDischarging)
}

fn check_overdue(e: &Estimate, track: &mut Tracking, cfg: &PeerTableConfig) -> Option<Suspicion> {
    if e.phase != Phase::Returning {
        track.returning_since = None;
        return None;
    }
    let since = *track.returning_since.get_or_insert(e.stamp);
    let limit = e.discharge.t_a_full() + cfg.overdue_slack;
    (e.stamp - since > limit).then_some(Suspicion::Overdue)
}
