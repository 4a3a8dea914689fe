//! The exact solver first, Clarabel for what it cannot certify.

use super::exact::ExactQp;
use super::{Backend, ClarabelQp, Objective, Row, SolveReport, SolveStatus, StageSolver, DIM};

/// [`ExactQp`] for every stage it solves; [`ClarabelQp`] when it finds no feasible candidate
/// (infeasible rows, or data too degenerate for the enumeration), so that nothing the
/// interior-point solver would solve is lost. The filter checks whatever either returns
/// against every row and the cone before accepting it.
#[derive(Debug, Clone, Default)]
pub struct HybridQp {
    exact: ExactQp,
    clarabel: ClarabelQp,
    /// Stages the exact path solved / passed on to Clarabel.
    pub exact_solves: u64,
    pub clarabel_solves: u64,
}

impl HybridQp {
    pub fn new(max_iter: u32) -> Self {
        Self {
            exact: ExactQp::new(),
            clarabel: ClarabelQp::new(max_iter),
            exact_solves: 0,
            clarabel_solves: 0,
        }
    }
}

impl StageSolver for HybridQp {
    fn solve_stage(&mut self, objective: &Objective, rows: &[Row]) -> ([f64; DIM], SolveReport) {
        if let Some(z) = self.exact.solve(objective, rows) {
            self.exact_solves += 1;
            let report = SolveReport {
                status: SolveStatus::Solved,
                iterations: 0,
                backend: Backend::Exact,
            };
            return (z, report);
        }
        self.clarabel_solves += 1;
        self.clarabel.solve_stage(objective, rows)
    }
}
