//! The safety filter: a small QP over `z ∈ R³` solved exactly (active sets, the speed-limit
//! cone included; Clarabel for what the exact path cannot certify), with outcome reporting,
//! staged relaxation and a fallback command.
//!
//! The filter is framework-agnostic: FW1 uses `z = [u_x, u_y, η]` (5.33), FW2 `z = [η, u_x, u_y]`
//! (6.41). Rows `a · z ≥ rhs` carry a class (for reports) and a mask of the relaxation stages
//! they take part in. Stage 0 is the full problem; each later stage is a relaxed one. If no
//! stage yields an accepted solution the caller's fallback is returned.

pub mod exact;
mod hybrid;
mod qp;

use serde::{Deserialize, Serialize};

pub use hybrid::HybridQp;
pub use qp::ClarabelQp;

/// Dimension of the decision vector.
pub const DIM: usize = 3;

/// What a row stands for, so that outcomes and diagnostics can say which rows bind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RowClass {
    /// FW1 energy sufficiency (5.31); chapter 4's `h_s` (4.7).
    Energy,
    /// Chapter 4's overcharge protection `h_ov` (4.19).
    Overcharge,
    /// FW1 pairwise arrival-time separation (5.26), a member of the ε set; chapter 4's
    /// closest pair (4.45).
    Coordination,
    /// FW1 `V_m` lower bound (5.29); chapter 4's `E_min` bound (4.25).
    VmLower,
    /// FW1 `V_m` upper guard; chapter 4's `E_min ≤ Ē_m` (4.28).
    VmUpper,
    /// FW2 energy along the path (6.36).
    PathEnergy,
    /// FW2 progress `h_b = s`.
    PathProgress,
    /// FW2 tracking of the reference point `h_d`.
    PathTracking,
    /// Appendix A's motor-current limit (A.11).
    CurrentLimit,
    /// Appendix A's voltage barrier (A.20).
    DriveVoltage,
}

/// One linear row `a · z ≥ rhs`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub a: [f64; DIM],
    pub rhs: f64,
    pub class: RowClass,
    /// Bit `s` set: the row is part of stage `s`.
    pub stages: u8,
}

impl Row {
    /// `a · z − rhs`: non-negative when the row holds.
    pub fn slack(&self, z: &[f64; DIM]) -> f64 {
        dot(&self.a, z) - self.rhs
    }

    pub fn in_stage(&self, stage: u8) -> bool {
        self.stages & (1 << stage) != 0
    }

    /// Holds within the filter's acceptance tolerance.
    pub fn holds(&self, z: &[f64; DIM], tol: f64) -> bool {
        let scale = 1.0 + self.rhs.abs() + norm(&self.a) * norm(z);
        self.slack(z) >= -tol * scale
    }
}

/// `‖(z_i, z_j)‖ ≤ max`: the robot's speed limit as a second-order cone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedLimit {
    pub max: f64,
    pub axes: [usize; 2],
}

impl SpeedLimit {
    pub fn speed(&self, z: &[f64; DIM]) -> f64 {
        z[self.axes[0]].hypot(z[self.axes[1]])
    }
}

/// The QP's objective and cone: minimise `Σ w_k (z_k − z_nom,k)²` subject to the rows and
/// the optional speed limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Objective {
    pub weights: [f64; DIM],
    pub nominal: [f64; DIM],
    pub speed_limit: Option<SpeedLimit>,
}

/// A solver's verdict, mirrored from Clarabel so that it can be serialised and reported.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    Solved,
    AlmostSolved,
    PrimalInfeasible,
    DualInfeasible,
    MaxIterations,
    NumericalError,
    Other,
}

/// Which back-end solved a stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// The exact active-set solver ([`exact`]).
    Exact,
    /// Clarabel's interior point ([`ClarabelQp`]).
    #[default]
    Clarabel,
}

/// One solver call.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SolveReport {
    pub status: SolveStatus,
    /// Interior-point iterations (0 for the exact solver).
    pub iterations: u32,
    /// Who solved it.
    #[serde(default)]
    pub backend: Backend,
}

/// Why the filter returned the fallback command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FallbackReason {
    /// Every stage was infeasible (or failed) in the solver.
    Infeasible,
    /// The solver claimed success but the point broke a row or the speed limit.
    RejectedSolution,
    /// The problem data contained a NaN or infinity.
    NonFiniteData,
    /// FW1: even the straight return at `v_r` would arrive below `V_lb` by the battery model
    /// (5.6): no solve, the fastest straight return.
    ShortOfEnergy,
}

/// How the command came about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Resolution {
    /// The nominal input satisfied every row: no solve was needed.
    PassedThrough,
    /// Solved at stage 0: the nominal input was minimally modified.
    Modified,
    /// Solved only after dropping rows: `stage` is the first stage that was accepted.
    Relaxed { stage: u8 },
    /// No stage was accepted; the caller's fallback is commanded.
    Fallback { reason: FallbackReason },
}

/// The filter's answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterOutcome {
    pub z: [f64; DIM],
    pub resolution: Resolution,
    /// The last solver call, if any.
    pub last_solve: Option<SolveReport>,
    /// Solver calls made (0 when passed through).
    pub solves: u8,
    /// Total interior-point iterations over all calls.
    pub iterations: u32,
}

/// Tolerances of the acceptance check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterSettings {
    /// Relative tolerance on each row, scaled by `1 + |rhs| + ‖a‖‖z‖`.
    pub row_tol: f64,
    /// Relative tolerance on the speed limit.
    pub speed_tol: f64,
    /// Clarabel iteration cap per solve (for the stages the exact solver passes on).
    pub max_iter: u32,
}

impl Default for FilterSettings {
    fn default() -> Self {
        Self {
            row_tol: 1e-6,
            speed_tol: 1e-6,
            max_iter: 100,
        }
    }
}

/// A QP back-end: solves one stage. [`HybridQp`] (exact, then Clarabel) by default.
pub trait StageSolver {
    /// Solve `min Σ w (z − z_nom)²` s.t. the given rows and cone; return the point and report.
    fn solve_stage(&mut self, objective: &Objective, rows: &[Row]) -> ([f64; DIM], SolveReport);
}

/// The safety filter with its acceptance settings and a reusable solver back-end.
#[derive(Debug, Clone, Default)]
pub struct SafetyFilter<S = HybridQp> {
    pub settings: FilterSettings,
    solver: S,
    scratch: Vec<Row>,
}

impl SafetyFilter<HybridQp> {
    pub fn new(settings: FilterSettings) -> Self {
        Self {
            settings,
            solver: HybridQp::new(settings.max_iter),
            scratch: Vec::with_capacity(16),
        }
    }
}

impl<S: StageSolver> SafetyFilter<S> {
    pub fn with_solver(settings: FilterSettings, solver: S) -> Self {
        Self {
            settings,
            solver,
            scratch: Vec::with_capacity(16),
        }
    }

    /// Whether `z` satisfies every row of `stage` and the speed limit.
    pub fn accepts(&self, objective: &Objective, rows: &[Row], stage: u8, z: &[f64; DIM]) -> bool {
        z.iter().all(|v| v.is_finite())
            && rows
                .iter()
                .filter(|r| r.in_stage(stage))
                .all(|r| r.holds(z, self.settings.row_tol))
            && objective.speed_limit.is_none_or(|l| {
                l.speed(z) <= l.max * (1.0 + self.settings.speed_tol) + self.settings.speed_tol
            })
    }

    /// Run the filter over `stages` stages, falling back to `fallback`.
    pub fn filter(
        &mut self,
        objective: &Objective,
        rows: &[Row],
        stages: u8,
        fallback: [f64; DIM],
    ) -> FilterOutcome {
        self.filter_stages(objective, rows, 0..stages, fallback)
    }

    /// Run the filter over the stages `stages` only (a caller that builds a later stage's rows
    /// only when the earlier ones failed); the nominal command may pass through only when the
    /// range starts at stage 0.
    pub fn filter_stages(
        &mut self,
        objective: &Objective,
        rows: &[Row],
        stages: std::ops::Range<u8>,
        fallback: [f64; DIM],
    ) -> FilterOutcome {
        let data_finite = objective
            .weights
            .iter()
            .chain(objective.nominal.iter())
            .all(|v| v.is_finite())
            && objective.weights.iter().all(|w| *w > 0.0)
            && objective
                .speed_limit
                .is_none_or(|l| l.max.is_finite() && l.max >= 0.0)
            && rows
                .iter()
                .all(|r| r.rhs.is_finite() && r.a.iter().all(|v| v.is_finite()));
        let mut out = FilterOutcome {
            z: fallback,
            resolution: Resolution::Fallback {
                reason: FallbackReason::NonFiniteData,
            },
            last_solve: None,
            solves: 0,
            iterations: 0,
        };
        if !data_finite {
            return out;
        }
        if stages.start == 0 && self.accepts(objective, rows, 0, &objective.nominal) {
            out.z = objective.nominal;
            out.resolution = Resolution::PassedThrough;
            return out;
        }
        let mut reason = FallbackReason::Infeasible;
        for stage in stages {
            self.scratch.clear();
            self.scratch
                .extend(rows.iter().filter(|r| r.in_stage(stage)).copied());
            if axis_bounds_conflict(objective, &self.scratch, self.settings.row_tol) {
                // Two rows on one variable alone contradict each other (a squeeze between
                // peers): no solver could return a point the acceptance test passes.
                continue;
            }
            let (z, report) = self.solver.solve_stage(objective, &self.scratch);
            out.solves += 1;
            out.iterations += report.iterations;
            out.last_solve = Some(report);
            if report.status != SolveStatus::Solved {
                continue;
            }
            if !self.accepts(objective, rows, stage, &z) {
                reason = FallbackReason::RejectedSolution;
                continue;
            }
            out.z = clamp_speed(objective, z);
            out.resolution = if stage == 0 {
                Resolution::Modified
            } else {
                Resolution::Relaxed { stage }
            };
            return out;
        }
        out.resolution = Resolution::Fallback { reason };
        out
    }
}

/// Whether the rows that act on one variable alone bound it to an empty interval by more than
/// the acceptance tolerance, so that no point could pass [`SafetyFilter::accepts`]: the stage
/// is skipped without a solve (a squeeze between peers would otherwise cost an interior-point
/// solve to prove it infeasible).
fn axis_bounds_conflict(objective: &Objective, rows: &[Row], tol: f64) -> bool {
    (0..DIM).any(|axis| {
        // (bound, |rhs|, |gain|) of the tightest lower and upper bound.
        let (mut lo, mut hi) = ((f64::NEG_INFINITY, 0.0, 1.0), (f64::INFINITY, 0.0, 1.0));
        for r in rows {
            let g = r.a[axis];
            if g == 0.0 || (0..DIM).any(|k| k != axis && r.a[k] != 0.0) {
                continue;
            }
            let bound = (r.rhs / g, r.rhs.abs(), g.abs());
            if g > 0.0 && bound.0 > lo.0 {
                lo = bound;
            } else if g < 0.0 && bound.0 < hi.0 {
                hi = bound;
            }
        }
        if !(lo.0.is_finite() && hi.0.is_finite() && lo.0 > hi.0) {
            return false;
        }
        // An accepted z may miss a row by tol (1 + |rhs| + |g| ‖z‖); bound ‖z‖ generously.
        let u = objective.speed_limit.map_or_else(
            || norm(&objective.nominal),
            |l| l.max.max(norm(&objective.nominal)),
        );
        let z = u + lo.0.abs() + hi.0.abs();
        let slack = |(_, r, g): (f64, f64, f64)| tol * (1.0 + r + g * z) / g;
        lo.0 - hi.0 > 2.0 * (slack(lo) + slack(hi))
    })
}

/// Remove the solver's tolerance-sized overshoot of the speed limit.
fn clamp_speed(objective: &Objective, mut z: [f64; DIM]) -> [f64; DIM] {
    if let Some(l) = objective.speed_limit {
        let s = l.speed(&z);
        if s > l.max && s > 0.0 {
            let k = l.max / s;
            z[l.axes[0]] *= k;
            z[l.axes[1]] *= k;
        }
    }
    z
}

pub(crate) fn dot(a: &[f64; DIM], b: &[f64; DIM]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn norm(a: &[f64; DIM]) -> f64 {
    dot(a, a).sqrt()
}
