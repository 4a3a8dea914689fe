//! An exact active-set enumeration solver for the polyhedral case (no speed-limit cone).
//!
//! `min Σ w_k (z_k − n_k)²` s.t. `G z ≥ h` is strictly convex, so its optimum is the unique
//! KKT point. For every set `S` of at most `DIM` rows, solve the equality-constrained problem
//! `z = n + (2W)⁻¹ G_Sᵀ λ`, `G_S z = h_S`; the KKT point is primal feasible with `λ ≥ 0`.
//! Used to check Clarabel in property tests and as the baseline in benchmarks.

use super::{Objective, Row, SolveReport, SolveStatus, StageSolver, DIM};
use nalgebra::{SMatrix, SVector};

/// The enumeration solver. Only for problems without a speed limit.
#[derive(Debug, Clone, Copy, Default)]
pub struct ExactQp {
    /// Feasibility tolerance used to accept a KKT candidate.
    pub tol: f64,
}

impl ExactQp {
    pub fn new() -> Self {
        Self { tol: 1e-9 }
    }

    /// The optimum, or `None` when the rows are infeasible.
    pub fn solve(&self, objective: &Objective, rows: &[Row]) -> Option<[f64; DIM]> {
        let m = rows.len();
        let n = SVector::<f64, DIM>::from(objective.nominal);
        let winv = SVector::<f64, DIM>::from(objective.weights.map(|w| 0.5 / w));
        let mut best: Option<([f64; DIM], f64)> = None;
        let mut subset = [0usize; DIM];
        for size in 0..=DIM.min(m) {
            let mut combo: Vec<usize> = (0..size).collect();
            loop {
                subset[..size].copy_from_slice(&combo);
                if let Some(z) = self.kkt_point(&n, &winv, rows, &subset[..size]) {
                    let cost: f64 = (0..DIM)
                        .map(|k| objective.weights[k] * (z[k] - n[k]).powi(2))
                        .sum();
                    if best.is_none_or(|(_, c)| cost < c) {
                        best = Some((z, cost));
                    }
                }
                if !next_combination(&mut combo, m) {
                    break;
                }
            }
        }
        best.map(|(z, _)| z)
    }

    fn kkt_point(
        &self,
        n: &SVector<f64, DIM>,
        winv: &SVector<f64, DIM>,
        rows: &[Row],
        set: &[usize],
    ) -> Option<[f64; DIM]> {
        let k = set.len();
        let mut lambda = [0.0; DIM];
        if k > 0 {
            // M = G_S (2W)⁻¹ G_Sᵀ, r = h_S − G_S n, padded to DIM×DIM with an identity block.
            let mut mat = SMatrix::<f64, DIM, DIM>::identity();
            let mut r = SVector::<f64, DIM>::zeros();
            for (i, &ri) in set.iter().enumerate() {
                let gi = SVector::<f64, DIM>::from(rows[ri].a);
                r[i] = rows[ri].rhs - gi.dot(n);
                for (j, &rj) in set.iter().enumerate() {
                    let gj = SVector::<f64, DIM>::from(rows[rj].a);
                    mat[(i, j)] = gi.component_mul(winv).dot(&gj);
                }
            }
            let lu = mat.lu();
            if lu.determinant().abs() < 1e-14 {
                return None;
            }
            let l = lu.solve(&r)?;
            for i in 0..k {
                if l[i] < -self.tol {
                    return None;
                }
                lambda[i] = l[i];
            }
        }
        let mut z = *n;
        for (i, &ri) in set.iter().enumerate() {
            z += SVector::<f64, DIM>::from(rows[ri].a).component_mul(winv) * lambda[i];
        }
        let z: [f64; DIM] = z.into();
        let feasible = rows
            .iter()
            .all(|r| r.slack(&z) >= -self.tol * (1.0 + r.rhs.abs()));
        feasible.then_some(z)
    }
}

/// Advance `combo` (strictly increasing indices below `m`) to the next combination.
fn next_combination(combo: &mut [usize], m: usize) -> bool {
    let k = combo.len();
    for i in (0..k).rev() {
        if combo[i] < m - k + i {
            combo[i] += 1;
            for j in i + 1..k {
                combo[j] = combo[j - 1] + 1;
            }
            return true;
        }
    }
    false
}

impl StageSolver for ExactQp {
    fn solve_stage(&mut self, objective: &Objective, rows: &[Row]) -> ([f64; DIM], SolveReport) {
        let status_of = |s| SolveReport {
            status: s,
            iterations: 0,
        };
        if objective.speed_limit.is_some() {
            return (objective.nominal, status_of(SolveStatus::Other));
        }
        match self.solve(objective, rows) {
            Some(z) => (z, status_of(SolveStatus::Solved)),
            None => (objective.nominal, status_of(SolveStatus::PrimalInfeasible)),
        }
    }
}
