//! The station's capacity answers: the fleet it sees (or a what-if) turned into a
//! [`CapacityQuery`], and every figure checked for being physical before it is published.

use homeward_common::battery::ExponentialBattery;
use homeward_common::capacity::{
    capacity_report, CapacityError, CapacityQuery, CapacityReport, FleetDischarge, RobotDischarge,
};
use homeward_common::ids::RobotId;
use homeward_common::wire::{Discharge, DischargeModel, ModelKind};

use super::selector::WhatIf;
use super::status::{CapacityStatus, FleetKind};

/// Why a capacity question could not be answered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CapacityRequestError {
    /// No robot is seen, no battery is configured, and the selector gives none.
    #[error(
        "no robot is seen and no fallback battery is configured: give v0, k_b, k_e and v_lb in \
         the selector (or `capacity_discharge` in the station config)"
    )]
    NoBattery,
    /// No robot is seen and the selector gives no `robots`.
    #[error("no robot is seen: give `robots=N` in the selector")]
    NoRobots,
    /// The capacity module refused the inputs.
    #[error(transparent)]
    Capacity(#[from] CapacityError),
    /// The answer holds a figure that is not finite or not physical.
    #[error("no physical answer: {0}")]
    NotPhysical(String),
    /// A linear fleet (chapter 4): its battery comes from the robots' estimates, and the
    /// exponential model's overrides do not apply.
    #[error(
        "the fleet runs the linear battery: {0} (its battery comes from the robots' estimates; \
         give robots, delta_t or t_ch only)"
    )]
    Linear(&'static str),
}

/// What the station asks of the capacity module: its configuration's part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Defaults {
    /// s, `T_ch`.
    pub t_ch: f64,
    /// s, `δ_t`.
    pub delta_t: f64,
    /// Battery for answers when no robot is seen.
    pub fallback: Option<Discharge>,
    /// The model the fleet runs (the station's peer table refuses the other).
    pub model: ModelKind,
}

fn t_a_full(d: &Discharge) -> f64 {
    ExponentialBattery::new(d.v0, d.k_b, d.k_e)
        .map(|b| b.full_discharge_time(d.v_lb))
        .ok()
        .filter(|t| t.is_finite())
        .unwrap_or(f64::INFINITY)
}

/// The capacity query for the robots `seen` (with their advertised discharge) under the
/// overrides of `what_if`.
///
/// * Battery overridden (any of `v0`, `k_b`, `k_e`, `v_lb`) or no robot seen: a homogeneous
///   fleet whose battery is the neediest seen robot's (or the fallback), with the given
///   parameters replaced.
/// * Every seen robot advertises the same discharge: homogeneous, `N` = robots seen.
/// * Otherwise heterogeneous (Remark 9), common `v0` required, `v_lb` the highest advertised;
///   with `robots=N` other than the count seen, homogeneous with the neediest robot's battery
///   (the conservative answer).
pub fn query(
    seen: &[(RobotId, DischargeModel)],
    defaults: &Defaults,
    what_if: &WhatIf,
) -> Result<(CapacityQuery, FleetKind), CapacityRequestError> {
    if defaults.model == ModelKind::Linear {
        return linear_query(seen, defaults, what_if);
    }
    // The table holds one model: every seen robot is exponential.
    let seen: Vec<(RobotId, Discharge)> = seen
        .iter()
        .filter_map(|(r, d)| d.exponential().map(|d| (r.clone(), *d)))
        .collect();
    let seen = seen.as_slice();
    let t_ch = what_if.t_ch.unwrap_or(defaults.t_ch);
    let delta_t = Some(what_if.delta_t.unwrap_or(defaults.delta_t));
    let neediest = seen
        .iter()
        .map(|(_, d)| *d)
        .min_by(|a, b| t_a_full(a).total_cmp(&t_a_full(b)));
    let all_same = seen.windows(2).all(|w| w[0].1 == w[1].1);
    let robots = what_if.robots.unwrap_or(seen.len() as u64);
    let homogeneous = |d: Discharge| -> Result<CapacityQuery, CapacityRequestError> {
        if robots == 0 {
            return Err(CapacityRequestError::NoRobots);
        }
        Ok(CapacityQuery::Exponential {
            fleet: FleetDischarge::Homogeneous {
                battery: ExponentialBattery::new(d.v0, d.k_b, d.k_e)
                    .map_err(CapacityError::from)?,
                robots,
            },
            v_lb: d.v_lb,
            t_ch,
            delta_t,
        })
    };
    if what_if.overrides_battery() || seen.is_empty() {
        let given = &what_if.battery;
        let d = match neediest.or(defaults.fallback) {
            Some(base) => given.over(base),
            None => given.complete().ok_or(CapacityRequestError::NoBattery)?,
        };
        return Ok((homogeneous(d)?, FleetKind::Homogeneous));
    }
    if all_same || robots != seen.len() as u64 {
        let d = if all_same { Some(seen[0].1) } else { neediest };
        let d = d.ok_or(CapacityRequestError::NoBattery)?;
        return Ok((homogeneous(d)?, FleetKind::Homogeneous));
    }
    let v_lb = seen.iter().map(|(_, d)| d.v_lb).fold(f64::MIN, f64::max);
    Ok((
        CapacityQuery::Exponential {
            fleet: heterogeneous(seen)?,
            v_lb,
            t_ch,
            delta_t,
        },
        FleetKind::Heterogeneous,
    ))
}

/// A linear fleet's query (chapter 4, `LinearCapacity`): `N` the robots seen (or
/// `robots=N`), the battery the neediest seen robot's (the shortest `(E_max − E_lb)/k_e`),
/// `δ_t` the configured one (or `delta_t=`). A linear robot recharges at `k_ch` for as long as
/// it needs, so `t_ch` plays no part.
fn linear_query(
    seen: &[(RobotId, DischargeModel)],
    defaults: &Defaults,
    what_if: &WhatIf,
) -> Result<(CapacityQuery, FleetKind), CapacityRequestError> {
    if what_if.overrides_battery() {
        return Err(CapacityRequestError::Linear(
            "v0, k_b, k_e and v_lb describe the exponential model",
        ));
    }
    let neediest = seen
        .iter()
        .filter(|(_, d)| d.linear().is_some())
        .min_by(|a, b| a.1.t_a_full().total_cmp(&b.1.t_a_full()))
        .and_then(|(_, d)| d.linear().copied())
        .ok_or(CapacityRequestError::Linear("no robot is seen"))?;
    let all_same = seen.windows(2).all(|w| w[0].1 == w[1].1);
    let robots = what_if.robots.unwrap_or(seen.len() as u64);
    if robots == 0 {
        return Err(CapacityRequestError::NoRobots);
    }
    let battery = neediest.build().map_err(CapacityError::from)?;
    let kind = if all_same {
        FleetKind::Homogeneous
    } else {
        FleetKind::Heterogeneous
    };
    Ok((
        CapacityQuery::Linear {
            battery,
            robots,
            delta_t: Some(what_if.delta_t.unwrap_or(defaults.delta_t)),
        },
        kind,
    ))
}

/// Every seen robot with its own discharge (Remark 9), the first one's `v0` for all.
fn heterogeneous(seen: &[(RobotId, Discharge)]) -> Result<FleetDischarge, CapacityError> {
    let mut members = Vec::with_capacity(seen.len());
    for (id, d) in seen {
        let battery =
            ExponentialBattery::new(d.v0, d.k_b, d.k_e).map_err(|source| CapacityError::Robot {
                id: id.clone(),
                source,
            })?;
        members.push(RobotDischarge {
            id: id.clone(),
            battery,
        });
    }
    Ok(FleetDischarge::Heterogeneous {
        v0: seen[0].1.v0,
        robots: members,
    })
}

/// Makes every figure of `report` mean something: times must be finite and not negative (else
/// the answer is refused), and a `V̄_m` (the fleet's or a robot's) that is not finite or not
/// between `V_lb` and `V0` is withheld (`null`) and named: above `V0` it is a schedule no
/// battery can keep, and a number such as 3e174 V would only mislead. Returns the problems;
/// with any, the report is marked infeasible.
pub fn make_physical(report: &mut CapacityReport) -> Result<Vec<String>, CapacityRequestError> {
    let mut bad_times = Vec::new();
    let mut time = |name: &str, x: f64| {
        if !x.is_finite() || x < 0.0 {
            bad_times.push(format!("{name} is not a finite time >= 0 s"));
        }
    };
    time("T_a,full", report.t_a_full);
    time("delta_t,cr", report.delta_t_cr);
    time("T_ch", report.t_ch);
    if let Some(t) = report.t_ch_cr {
        time("T_ch,cr", t);
    }
    if !bad_times.is_empty() {
        return Err(CapacityRequestError::NotPhysical(bad_times.join("; ")));
    }
    let v0 = report.v0.unwrap_or(f64::INFINITY);
    let v_lb = report.v_lb.unwrap_or(f64::NEG_INFINITY);
    // 1 µV of slack for rounding at the ends.
    let physical = |v: f64| v.is_finite() && v <= v0 + 1e-6 && v >= v_lb - 1e-6;
    let mut problems = Vec::new();
    let range = format!(
        "between V_lb and V0 ({} to {} V)",
        report.v_lb.map_or("?".into(), |x| x.to_string()),
        report.v0.map_or("?".into(), |x| x.to_string()),
    );
    if report.v_m_bar.is_some_and(|v| !physical(v)) {
        report.v_m_bar = None;
        problems.push(format!(
            "V_m,bar is not {range}: the fleet cannot keep delta_t"
        ));
    }
    for r in report.per_robot.iter_mut().flatten() {
        if r.v_m_bar.is_some_and(|v| !physical(v)) {
            r.v_m_bar = None;
            problems.push(format!("V_m,bar of robot `{}` is not {range}", r.id));
        }
    }
    if !problems.is_empty() {
        report.feasible = false;
    }
    Ok(problems)
}

/// The capacity report of `query`, with its figures made physical and the problems found.
pub fn report(
    query: &CapacityQuery,
) -> Result<(CapacityReport, Vec<String>), CapacityRequestError> {
    let mut report = capacity_report(query)?;
    let problems = make_physical(&mut report)?;
    Ok((report, problems))
}

/// The status section for an answer (or its error). Problems found by [`make_physical`] are
/// an error state: `feasible: false`, the problems in `error` and among the alarms.
pub fn status(
    answer: Result<(CapacityReport, Vec<String>, FleetKind), CapacityRequestError>,
) -> CapacityStatus {
    match answer {
        Ok((report, problems, fleet)) => {
            let mut alarms: Vec<String> =
                report.violations.iter().map(ToString::to_string).collect();
            alarms.extend(problems.iter().cloned());
            CapacityStatus {
                feasible: Some(report.feasible),
                v_m_bar: report.v_m_bar,
                delta_t_cr: Some(report.delta_t_cr),
                max_robots: report.max_robots,
                alarms,
                fleet: Some(fleet),
                error: (!problems.is_empty()).then(|| problems.join("; ")),
                report: Some(report),
            }
        }
        Err(e) => CapacityStatus {
            feasible: matches!(e, CapacityRequestError::NotPhysical(_)).then_some(false),
            v_m_bar: None,
            delta_t_cr: None,
            max_robots: None,
            alarms: Vec::new(),
            fleet: None,
            error: Some(e.to_string()),
            report: None,
        },
    }
}
