//! The chapter-4 reproduction (§4.5.1): robots with the linear battery (4.6) that charge in
//! place, each behind its own [`LinearAgent`], covering the arena while they share one
//! charging region.
//!
//! Lockstep and deterministic: every robot sees every other's `T_L` of the previous step
//! (the complete graph of the chapter's assumption 1, without delay); the battery integrates
//! (4.6) with the region membership at the start of each step.

use homeward_common::agent::PeerView;
use homeward_common::capacity::{linear_e_m_bar, LinearCapacity};
use homeward_common::linear::{LinearAgent, LinearError, LinearInput, LinearParams};
use homeward_common::wire::Phase;
use homeward_common::Vec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::fleet::Series;
use crate::mission::{random_point, Arena, Mission, MissionConfig, MissionError, WorldView};
use crate::plant::{Body, Kinematics};

/// One run's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearRun {
    pub params: LinearParams,
    pub robots: usize,
    pub kinematics: Kinematics,
    /// s, control and integration period.
    pub dt: f64,
    /// s, simulated time.
    pub duration: f64,
    /// s, between samples of the plotted series.
    pub sample: f64,
    pub seed: u64,
    pub arena: Arena,
}

impl LinearRun {
    /// §4.5.1: seven robots covering the 6 m × 6 m square around the station, Table 4.1,
    /// `δ_t` = 20 s, speed limit 0.3 m/s, 20 Hz.
    pub fn section_4_5_1(kinematics: Kinematics, duration: f64, seed: u64) -> Self {
        Self {
            params: LinearParams::section_4_5_1(Some(0.3)),
            robots: 7,
            kinematics,
            dt: 0.05,
            duration,
            sample: 0.5,
            seed,
            arena: Arena::default(),
        }
    }
}

/// Why a run could not start or continue.
#[derive(Debug, thiserror::Error)]
pub enum LinearRunError {
    #[error(transparent)]
    Linear(#[from] LinearError),
    #[error(transparent)]
    Mission(#[from] MissionError),
    #[error("robot {robot} at t = {t} s: {source}")]
    Step {
        robot: usize,
        t: f64,
        source: LinearError,
    },
}

/// One visit to the charging region.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Visit {
    pub robot: usize,
    /// s, when it entered and left (NaN while still inside at the end).
    pub arrived: f64,
    pub left: f64,
    /// V, on entry and on leaving.
    pub e_in: f64,
    pub e_out: f64,
    /// V, the greatest `E` during the visit.
    pub e_peak: f64,
}

/// What a run measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinearSummary {
    pub robots: usize,
    pub delta_t: f64,
    pub delta_t_cr: f64,
    /// s, `(E_max − E_lb)/k_ch`.
    pub recharge_time: f64,
    pub duration: f64,
    /// V, the least `E` of any robot over the run, and `E_lb`.
    pub min_e: f64,
    pub e_lb: f64,
    /// V, the least `E_min` of any robot.
    pub min_e_min: f64,
    /// V, the greatest `E` and `E_max`; the overshoot `max(0, max E − E_max)`.
    pub max_e: f64,
    pub e_max: f64,
    pub overshoot: f64,
    /// Visits whose greatest `E` exceeded `E_max`.
    pub overshooting_visits: usize,
    pub visits: Vec<Visit>,
    /// s, gaps between consecutive arrivals of the fleet (any robots).
    pub gaps: Vec<f64>,
    pub min_gap: Option<f64>,
    pub median_gap: Option<f64>,
    /// Steps with two or more robots in the region.
    pub overlap_steps: u64,
    /// s, time inside per completed visit: least, median, greatest.
    pub stay: Option<[f64; 3]>,
    /// Steps whose motion or `η` pass fell back.
    pub fallbacks: u64,
}

/// Per-robot state.
struct Robot {
    agent: LinearAgent,
    body: Body,
    e: f64,
    e_min: f64,
    /// s, entry time while inside.
    arrived: Option<f64>,
    /// s, the last entry (kept after leaving).
    last_arrival: Option<f64>,
}

/// Run `run` to its end: the summary and the series of `E`, `E_min` and `D`.
pub fn simulate(run: &LinearRun) -> Result<(LinearSummary, Series), LinearRunError> {
    let p = run.params;
    p.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(run.seed);
    let keep_out = MissionConfig::default().station.delta_safe;
    let u_max = p.u_max.unwrap_or(0.3);
    let mut mission = Mission::new(
        MissionConfig::default(),
        run.robots,
        run.arena,
        p.station.center,
        p.station.radius,
        u_max,
        run.seed,
    )?;
    // Assumption 3: every battery full; E_min drawn in [E_lb, Ē_m] (4.28) for coordination
    // to sort out.
    let e_m_bar = linear_e_m_bar(&p.battery, p.delta_t);
    let mut robots = (0..run.robots)
        .map(|k| {
            let x = random_point(&mut rng, &run.arena, p.station.center, keep_out + 0.2, 0.2);
            let heading = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
            Ok(Robot {
                agent: LinearAgent::new(format!("r{k}"), p)?,
                body: Body::new(x, heading, run.kinematics, u_max),
                e: p.battery.e_max(),
                e_min: rng.gen_range(p.battery.e_lb()..e_m_bar),
                arrived: None,
                last_arrival: None,
            })
        })
        .collect::<Result<Vec<_>, LinearError>>()?;
    let mut m = Measures::new(&p, run);
    let steps = (run.duration / run.dt).round() as u64;
    let every = ((run.sample / run.dt).round() as u64).max(1);
    for step in 0..steps {
        let t = step as f64 * run.dt;
        if step % every == 0 {
            m.sample(t, &p, &robots);
        }
        advance(run, &mut mission, &mut robots, t, &mut m)?;
    }
    Ok(m.finish(&p, run))
}

/// One lockstep period: every robot's nominal, step and plant.
fn advance(
    run: &LinearRun,
    mission: &mut Mission,
    robots: &mut [Robot],
    t: f64,
    m: &mut Measures,
) -> Result<(), LinearRunError> {
    let p = &run.params;
    let positions: Vec<Vec2> = robots.iter().map(|r| r.body.position).collect();
    let headings: Vec<Option<f64>> = robots
        .iter()
        .map(|r| r.body.kinematics.handle().map(|_| r.body.heading))
        .collect();
    let charging: Vec<bool> = positions.iter().map(|x| p.station.contains(*x)).collect();
    let world = WorldView {
        time: t,
        dt: run.dt,
        positions: &positions,
        headings: &headings,
        charging: &charging,
        obstacles: &[],
    };
    // A robot that arrived less than δ_t ago shows its arrival (as a peer table would keep
    // the stamp of its first charging estimate), even if it has left already.
    let arrivals: Vec<(String, f64, Phase)> = robots
        .iter()
        .map(|r| match r.last_arrival.filter(|a| t - a < p.delta_t) {
            Some(a) => (r.agent.id().to_owned(), a - t, Phase::Charging),
            None => {
                let t_l = p.battery.arrival_time(r.e, r.e_min);
                (r.agent.id().to_owned(), t_l, Phase::Mission)
            }
        })
        .collect();
    if charging.iter().filter(|c| **c).count() > 1 {
        m.overlap_steps += 1;
    }
    for (k, r) in robots.iter_mut().enumerate() {
        let u_nom = mission.nominal(k, &world)?;
        let peers: Vec<PeerView<'_>> = arrivals
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != k)
            .map(|(_, (id, t_a, phase))| PeerView {
                id,
                t_a: *t_a,
                phase: *phase,
            })
            .collect();
        let out = r
            .agent
            .step(&LinearInput {
                position: r.body.position,
                energy: r.e,
                e_min: r.e_min,
                peers: &peers,
                u_nom,
                dt: run.dt,
            })
            .map_err(|source| LinearRunError::Step {
                robot: k,
                t,
                source,
            })?;
        let fell_back = |res| matches!(res, homeward_common::filter::Resolution::Fallback { .. });
        if fell_back(out.motion) || fell_back(out.schedule) {
            m.fallbacks += 1;
        }
        r.e += p.battery.rate(charging[k]) * run.dt;
        r.e_min = out.e_min;
        r.body.advance(out.u, run.dt);
        m.track(k, r, p.station.contains(r.body.position), t + run.dt);
    }
    Ok(())
}

/// Running measurements.
struct Measures {
    series: Series,
    visits: Vec<Visit>,
    min_e: f64,
    max_e: f64,
    min_e_min: f64,
    overlap_steps: u64,
    fallbacks: u64,
    e_max: f64,
}

impl Measures {
    fn new(p: &LinearParams, run: &LinearRun) -> Self {
        Self {
            series: Series {
                voltage: vec![Vec::new(); run.robots],
                v_m: vec![Vec::new(); run.robots],
                distance: vec![Vec::new(); run.robots],
                v_lb: p.battery.e_lb(),
                ..Series::default()
            },
            visits: Vec::new(),
            min_e: f64::INFINITY,
            max_e: f64::NEG_INFINITY,
            min_e_min: f64::INFINITY,
            overlap_steps: 0,
            fallbacks: 0,
            e_max: p.battery.e_max(),
        }
    }

    fn sample(&mut self, t: f64, p: &LinearParams, robots: &[Robot]) {
        self.series.time.push(t);
        for (k, r) in robots.iter().enumerate() {
            self.series.voltage[k].push(r.e);
            self.series.v_m[k].push(r.e_min);
            self.series.distance[k].push(p.station.distance(r.body.position));
        }
        self.series.min_h_c.push(f64::NAN);
    }

    /// Extremes, and entries and exits of the region at time `t` (end of the step).
    fn track(&mut self, k: usize, r: &mut Robot, inside: bool, t: f64) {
        self.min_e = self.min_e.min(r.e);
        self.max_e = self.max_e.max(r.e);
        self.min_e_min = self.min_e_min.min(r.e_min);
        let last = self.visits.iter_mut().rev().find(|v| v.robot == k);
        match (inside, r.arrived, last) {
            (true, None, _) => {
                r.arrived = Some(t);
                r.last_arrival = Some(t);
                self.visits.push(Visit {
                    robot: k,
                    arrived: t,
                    left: f64::NAN,
                    e_in: r.e,
                    e_out: f64::NAN,
                    e_peak: r.e,
                });
            }
            (true, Some(_), Some(v)) => v.e_peak = v.e_peak.max(r.e),
            (false, Some(_), Some(v)) => {
                r.arrived = None;
                v.left = t;
                v.e_out = r.e;
                v.e_peak = v.e_peak.max(r.e);
            }
            _ => {}
        }
    }

    fn finish(mut self, p: &LinearParams, run: &LinearRun) -> (LinearSummary, Series) {
        self.visits
            .sort_by(|a, b| a.arrived.total_cmp(&b.arrived).then(a.robot.cmp(&b.robot)));
        let gaps: Vec<f64> = self
            .visits
            .windows(2)
            .map(|w| w[1].arrived - w[0].arrived)
            .collect();
        let mut stays: Vec<f64> = self
            .visits
            .iter()
            .map(|v| v.left - v.arrived)
            .filter(|s| s.is_finite())
            .collect();
        stays.sort_by(f64::total_cmp);
        let capacity = LinearCapacity::new(p.battery, run.robots as u64).ok();
        let summary = LinearSummary {
            robots: run.robots,
            delta_t: p.delta_t,
            delta_t_cr: capacity.map_or(f64::NAN, |c| c.delta_t_cr()),
            recharge_time: p.battery.recharge_time(),
            duration: run.duration,
            min_e: self.min_e,
            e_lb: p.battery.e_lb(),
            min_e_min: self.min_e_min,
            max_e: self.max_e,
            e_max: self.e_max,
            overshoot: (self.max_e - self.e_max).max(0.0),
            overshooting_visits: self.visits.iter().filter(|v| v.e_peak > self.e_max).count(),
            min_gap: gaps.iter().copied().reduce(f64::min),
            median_gap: median(&gaps),
            gaps,
            overlap_steps: self.overlap_steps,
            stay: (!stays.is_empty()).then(|| {
                [
                    stays[0],
                    median(&stays).unwrap_or(f64::NAN),
                    stays[stays.len() - 1],
                ]
            }),
            fallbacks: self.fallbacks,
            visits: self.visits,
        };
        (summary, self.series)
    }
}

/// The median of `v` (any order); `None` when empty.
pub fn median(v: &[f64]) -> Option<f64> {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(s[n / 2]),
        _ => Some(0.5 * (s[n / 2 - 1] + s[n / 2])),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Arrivals of a run, checked against the chapter's guarantees: no `E` below `E_lb`, one
    /// robot at a time in the region, consecutive arrivals at least `δ_t − tol` apart.
    fn assert_guarantees(s: &LinearSummary, tol: f64) {
        // E moves on a grid of k_e dt and k_ch dt; a robot that lands on E_lb exactly can read
        // 1e-11 V below it after thousands of float additions.
        assert!(
            s.min_e >= s.e_lb - 1e-9,
            "min E {} < E_lb {}",
            s.min_e,
            s.e_lb
        );
        assert!(s.min_e_min >= s.e_lb, "min E_min {}", s.min_e_min);
        assert_eq!(s.overlap_steps, 0);
        assert!(s.visits.len() >= 7, "{} visits", s.visits.len());
        let min_gap = s.min_gap.expect("several arrivals");
        assert!(
            min_gap >= s.delta_t - tol,
            "gap {min_gap} < {} - {tol}",
            s.delta_t
        );
    }

    #[test]
    fn section_4_5_1_first_cycles_keep_the_guarantees() {
        // 600 s: every robot's first arrival and the first recharges; seed 0.
        let run = LinearRun::section_4_5_1(Kinematics::SingleIntegrator, 600.0, 0);
        let (s, series) = simulate(&run).expect("valid run");
        // Tolerance 0.5 s: arrivals are seen at the 0.05 s steps and h_s tracks E_min only
        // to within its own margin (Lemma 1).
        assert_guarantees(&s, 0.5);
        // A single integrator charges no further than E_max (h_ov, (4.19)).
        assert!(s.max_e <= s.e_max, "max E {}", s.max_e);
        // Every visit leaves charged to within k_ch/β_ov = 0.1 V of E_max and a little more.
        for v in s.visits.iter().filter(|v| v.e_out.is_finite()) {
            assert!(v.e_out > s.e_max - 0.6, "{v:?}");
        }
        assert_eq!(series.voltage.len(), 7);
        assert!(!series.time.is_empty());
    }

    /// Seeds 1 and 2 over 2000 s: later cycles, where before the pass (a robot pinned at
    /// `Ē_m` moving behind a peer that cannot move later) the least gap fell to 7.45 s and
    /// 9.7 s, and where a rising `E_min` outran `h_s` (824 and 184 fallbacks).
    #[test]
    fn later_cycles_of_other_seeds_keep_the_guarantees() {
        let runs = [
            (Kinematics::SingleIntegrator, 1),
            (Kinematics::Unicycle { handle: 0.05 }, 2),
        ];
        for (kinematics, seed) in runs {
            let run = LinearRun::section_4_5_1(kinematics, 2000.0, seed);
            let (s, _) = simulate(&run).expect("valid run");
            assert_guarantees(&s, 0.5);
            assert!(s.visits.len() >= 60, "{} visits", s.visits.len());
            assert!(s.max_e <= s.e_max, "max E {}", s.max_e);
            assert_eq!(s.fallbacks, 0, "seed {seed}");
        }
    }

    #[test]
    fn runs_are_deterministic() {
        let run = LinearRun::section_4_5_1(Kinematics::SingleIntegrator, 60.0, 3);
        // As JSON: NaN (a visit still open, the unused h_c column) is not equal to itself.
        let json = |(s, series): (LinearSummary, Series)| {
            serde_json::to_string(&(s, series)).expect("serialisable")
        };
        let a = json(simulate(&run).expect("valid run"));
        assert_eq!(a, json(simulate(&run).expect("valid run")));
    }

    #[test]
    fn median_of_even_and_odd() {
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
    }
}
