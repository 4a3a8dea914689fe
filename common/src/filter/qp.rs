//! The Clarabel back-end: one interior-point solve per stage.
//!
//! Clarabel's standard form is `min ½ zᵀPz + qᵀz` s.t. `Az + s = b`, `s ∈ K`. A row
//! `a·z ≥ rhs` becomes `−a·z + s = −rhs`, `s ≥ 0`; the speed limit `‖(z_i, z_j)‖ ≤ m` becomes
//! `s = (m, z_i, z_j) ∈ SOC(3)`. A fresh solver is built per call: the problems are tiny and
//! their sparsity changes with the active rows, which Clarabel's update API must not see.

use super::{Backend, Objective, Row, SolveReport, SolveStatus, StageSolver, DIM};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

/// Clarabel with settings prepared once.
#[derive(Debug, Clone)]
pub struct ClarabelQp {
    settings: DefaultSettings<f64>,
    colptr: Vec<usize>,
    rowval: Vec<usize>,
    nzval: Vec<f64>,
    b: Vec<f64>,
}

impl Default for ClarabelQp {
    fn default() -> Self {
        Self::new(100)
    }
}

impl ClarabelQp {
    pub fn new(max_iter: u32) -> Self {
        let settings = DefaultSettings::<f64> {
            verbose: false,
            max_iter,
            // No rows with infinite bounds to remove; skip the presolve pass.
            presolve_enable: false,
            // Tighter than the defaults (1e-8): degenerate vertices of these 3-variable
            // problems otherwise leave errors of a few 1e-6 in z.
            tol_gap_abs: 1e-10,
            tol_gap_rel: 1e-10,
            tol_feas: 1e-10,
            tol_ktratio: 1e-8,
            ..DefaultSettings::default()
        };
        Self {
            settings,
            colptr: Vec::with_capacity(DIM + 1),
            rowval: Vec::with_capacity(32),
            nzval: Vec::with_capacity(32),
            b: Vec::with_capacity(16),
        }
    }

    /// Assemble the constraint matrix column by column (CSC) and the right-hand side.
    fn assemble(&mut self, objective: &Objective, rows: &[Row]) -> usize {
        let m_rows = rows.len();
        let cone_rows = if objective.speed_limit.is_some() {
            3
        } else {
            0
        };
        self.colptr.clear();
        self.rowval.clear();
        self.nzval.clear();
        self.b.clear();
        self.colptr.push(0);
        // Each row scaled to a unit normal: the same half-space, but gains of 1e6 (a pair of
        // almost tied arrival times) and 1e-3 no longer share one matrix unscaled.
        let scale = |r: &Row| {
            let n = super::norm(&r.a);
            if n > 0.0 {
                1.0 / n
            } else {
                1.0
            }
        };
        for c in 0..DIM {
            for (k, r) in rows.iter().enumerate() {
                if r.a[c] != 0.0 {
                    self.rowval.push(k);
                    self.nzval.push(-r.a[c] * scale(r));
                }
            }
            if let Some(l) = objective.speed_limit {
                for (j, axis) in l.axes.iter().enumerate() {
                    if *axis == c {
                        self.rowval.push(m_rows + 1 + j);
                        self.nzval.push(-1.0);
                    }
                }
            }
            self.colptr.push(self.rowval.len());
        }
        self.b.extend(rows.iter().map(|r| -r.rhs * scale(r)));
        if let Some(l) = objective.speed_limit {
            self.b.extend([l.max, 0.0, 0.0]);
        }
        m_rows + cone_rows
    }
}

impl StageSolver for ClarabelQp {
    fn solve_stage(&mut self, objective: &Objective, rows: &[Row]) -> ([f64; DIM], SolveReport) {
        let m = self.assemble(objective, rows);
        let p = CscMatrix::new(
            DIM,
            DIM,
            vec![0, 1, 2, 3],
            vec![0, 1, 2],
            objective.weights.iter().map(|w| 2.0 * w).collect(),
        );
        let q: Vec<f64> = (0..DIM)
            .map(|k| -2.0 * objective.weights[k] * objective.nominal[k])
            .collect();
        let a = CscMatrix::new(
            m,
            DIM,
            self.colptr.clone(),
            self.rowval.clone(),
            self.nzval.clone(),
        );
        let mut cones: Vec<SupportedConeT<f64>> = Vec::with_capacity(2);
        if !rows.is_empty() {
            cones.push(SupportedConeT::NonnegativeConeT(rows.len()));
        }
        if objective.speed_limit.is_some() {
            cones.push(SupportedConeT::SecondOrderConeT(3));
        }
        let failed = |status| {
            (
                objective.nominal,
                SolveReport {
                    status,
                    iterations: 0,
                    backend: Backend::Clarabel,
                },
            )
        };
        if m == 0 {
            // Nothing constrains z: the nominal is the optimum.
            return (
                objective.nominal,
                SolveReport {
                    status: SolveStatus::Solved,
                    iterations: 0,
                    backend: Backend::Clarabel,
                },
            );
        }
        let Ok(mut solver) = DefaultSolver::new(&p, &q, &a, &self.b, &cones, self.settings.clone())
        else {
            return failed(SolveStatus::NumericalError);
        };
        solver.solve();
        let sol = &solver.solution;
        let mut z = [0.0; DIM];
        for (k, v) in sol.x.iter().take(DIM).enumerate() {
            z[k] = *v;
        }
        (
            z,
            SolveReport {
                status: map_status(sol.status),
                iterations: sol.iterations,
                backend: Backend::Clarabel,
            },
        )
    }
}

fn map_status(s: SolverStatus) -> SolveStatus {
    match s {
        SolverStatus::Solved => SolveStatus::Solved,
        SolverStatus::AlmostSolved => SolveStatus::AlmostSolved,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            SolveStatus::PrimalInfeasible
        }
        SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
            SolveStatus::DualInfeasible
        }
        SolverStatus::MaxIterations | SolverStatus::MaxTime => SolveStatus::MaxIterations,
        SolverStatus::NumericalError | SolverStatus::InsufficientProgress => {
            SolveStatus::NumericalError
        }
        _ => SolveStatus::Other,
    }
}
