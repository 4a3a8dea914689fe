//! An exact active-set solver for the filter's QPs, the speed-limit cone included.
//!
//! `min Σ w_k (z_k − n_k)²` s.t. `G z ≥ h` and (optionally) `‖(z_p, z_q)‖ ≤ m` is strictly
//! convex, so its optimum `z*` is unique. Let `A` be the rows active at `z*`. Dropping the
//! inactive constraints (their multipliers are zero) leaves `z*` the optimum of
//!
//! * `min f` s.t. `G_A z = h_A` when the cone is inactive, a linear KKT system:
//!   `z = n + (2W)⁻¹ G_Aᵀ λ`, `G_A z = h_A`;
//! * `min f` s.t. `G_A z = h_A`, `‖P z‖ ≤ m` when it is active. Its KKT point, for the cone's
//!   multiplier `μ > 0`, minimises `f + μ ‖P z‖²` on the affine set; `‖P z(μ)‖` does not increase
//!   with `μ`, so `μ` is the root of `1/‖P z(μ)‖ − 1/m`, found by Newton's method safeguarded by
//!   bisection (the same KKT matrix gives `dz/dμ`).
//!
//! Every such candidate is computed for every `A` of at most three rows (two with the cone), and
//! the cheapest one that satisfies every row and the cone is the optimum: `z*` is among the
//! candidates, and every feasible candidate costs at least `f(z*)`. No allocation; at most
//! `Σ_{k≤3} C(m, k)` small solves, and the cone's candidates are only needed when the
//! polyhedral optimum breaks the speed limit. `None` means no candidate was feasible: the rows
//! are infeasible, or degenerate beyond what the enumeration certifies (the caller then asks
//! Clarabel, see [`super::HybridQp`]).

use super::{Backend, Objective, Row, SolveReport, SolveStatus, SpeedLimit, StageSolver, DIM};
use nalgebra::{SMatrix, SVector};

type Vec3 = SVector<f64, DIM>;

/// Newton steps on the cone's multiplier before giving up on an active set.
const MAX_NEWTON: usize = 100;

/// The exact solver.
#[derive(Debug, Clone, Copy)]
pub struct ExactQp {
    /// Feasibility tolerance used to accept a candidate, relative to each row's scale.
    pub tol: f64,
}

impl Default for ExactQp {
    fn default() -> Self {
        Self::new()
    }
}

/// A row as the solver uses it: unit normal, so that gains of 1e6 and 1e-3 share one scale.
#[derive(Debug, Clone, Copy)]
struct Unit {
    g: Vec3,
    h: f64,
}

/// At most this many rows take part (the filter's problems have a handful).
const MAX_ROWS: usize = 32;

impl ExactQp {
    pub fn new() -> Self {
        Self { tol: 1e-9 }
    }

    /// The optimum, or `None` when no candidate is feasible (see the [module docs](self)).
    pub fn solve(&self, objective: &Objective, rows: &[Row]) -> Option<[f64; DIM]> {
        if rows.len() > MAX_ROWS {
            return None;
        }
        let mut units = [Unit {
            g: Vec3::zeros(),
            h: 0.0,
        }; MAX_ROWS];
        for (u, r) in units.iter_mut().zip(rows) {
            let g = Vec3::from(r.a);
            let n = g.norm();
            let s = if n > 0.0 { 1.0 / n } else { 1.0 };
            *u = Unit {
                g: g * s,
                h: r.rhs * s,
            };
        }
        let units = &units[..rows.len()];
        let p = Problem {
            n: Vec3::from(objective.nominal),
            w: Vec3::from(objective.weights),
            rows: units,
            limit: objective.speed_limit,
            tol: self.tol,
        };
        let polyhedral = p.best(DIM, false);
        match (objective.speed_limit, polyhedral) {
            (None, best) => best.map(|(z, _)| z.into()),
            // The polyhedral optimum within the limit is the optimum.
            (Some(l), Some((z, _))) if p.within(&l, &z) => Some(z.into()),
            // Rows infeasible without the cone are infeasible with it.
            (Some(_), None) => None,
            (Some(_), Some(_)) => p.best(DIM - 1, true).map(|(z, _)| z.into()),
        }
    }
}

struct Problem<'a> {
    n: Vec3,
    w: Vec3,
    rows: &'a [Unit],
    limit: Option<SpeedLimit>,
    tol: f64,
}

impl Problem<'_> {
    fn cost(&self, z: &Vec3) -> f64 {
        (0..DIM)
            .map(|k| self.w[k] * (z[k] - self.n[k]).powi(2))
            .sum()
    }

    fn within(&self, l: &SpeedLimit, z: &Vec3) -> bool {
        z[l.axes[0]].hypot(z[l.axes[1]]) <= l.max * (1.0 + self.tol) + self.tol
    }

    /// Every row holds, and with `cone` the speed limit too.
    fn feasible(&self, z: &Vec3, cone: bool) -> bool {
        self.rows
            .iter()
            .all(|r| r.g.dot(z) - r.h >= -self.tol * (1.0 + r.h.abs()))
            && (!cone || self.limit.is_none_or(|l| self.within(&l, z)))
    }

    /// The cheapest feasible candidate over active sets of at most `max_set` rows, with the
    /// cone active (`cone`: candidates must also keep the limit) or ignored.
    fn best(&self, max_set: usize, cone: bool) -> Option<(Vec3, f64)> {
        let m = self.rows.len();
        let mut best: Option<(Vec3, f64)> = None;
        let mut set = [0usize; DIM];
        for size in 0..=max_set.min(m) {
            for (i, s) in set.iter_mut().enumerate().take(size) {
                *s = i;
            }
            loop {
                let candidate = if cone {
                    self.limit.and_then(|l| self.on_cone(&set[..size], &l))
                } else {
                    self.equality(&set[..size], 0.0, None).map(|(z, _)| z)
                };
                if let Some(z) = candidate.filter(|z| self.feasible(z, cone)) {
                    let c = self.cost(&z);
                    if best.is_none_or(|(_, b)| c < b) {
                        best = Some((z, c));
                    }
                }
                if !next_combination(&mut set[..size], m) {
                    break;
                }
            }
        }
        best
    }

    /// The minimiser of `f + μ‖P z‖²` on `G_S z = h_S` (`P` the cone's axes, `μ = 0` without
    /// the cone), and with `dz/dμ` when `limit` is given. `None` if `G_S` is rank-deficient.
    fn equality(&self, set: &[usize], mu: f64, limit: Option<&SpeedLimit>) -> Option<(Vec3, Vec3)> {
        // D = 2W + 2μ PᵀP (diagonal); z = D⁻¹(2W n + G_Sᵀ λ), G_S z = h_S.
        let mut d = self.w * 2.0;
        let mut on_cone = Vec3::zeros();
        if let Some(l) = limit {
            for &a in &l.axes {
                d[a] += 2.0 * mu;
                on_cone[a] = 1.0;
            }
        }
        let dinv = d.map(|v| 1.0 / v);
        let c = self.w.component_mul(&self.n) * 2.0;
        let z0 = c.component_mul(&dinv);
        let k = set.len();
        if k == 0 {
            // dz/dμ = −D⁻¹ (2 PᵀP z).
            let dz = -(on_cone.component_mul(&z0) * 2.0).component_mul(&dinv);
            return Some((z0, dz));
        }
        // M = G_S D⁻¹ G_Sᵀ, padded to 3×3 with an identity block.
        let mut mat = SMatrix::<f64, DIM, DIM>::identity();
        let mut r = Vec3::zeros();
        for (i, &ri) in set.iter().enumerate() {
            let gi = self.rows[ri].g;
            r[i] = self.rows[ri].h - gi.dot(&z0);
            for (j, &rj) in set.iter().enumerate() {
                mat[(i, j)] = gi.component_mul(&dinv).dot(&self.rows[rj].g);
            }
        }
        // Rank-deficient rows (parallel normals): relative to the diagonal, as D⁻¹ scales
        // every entry with the cone's multiplier.
        let diag: f64 = (0..k).map(|i| mat[(i, i)]).product();
        let lu = mat.lu();
        let det = lu.determinant().abs();
        // NaN data fails here too.
        if det.is_nan() || det <= 1e-12 * diag {
            return None;
        }
        let lambda = lu.solve(&r)?;
        let mut z = z0;
        for (i, &ri) in set.iter().enumerate() {
            z += self.rows[ri].g.component_mul(&dinv) * lambda[i];
        }
        // dz/dμ: the same system with right-hand side −2 PᵀP z, projected on G_S dz = 0.
        let b = -(on_cone.component_mul(&z) * 2.0);
        let dz0 = b.component_mul(&dinv);
        let mut r2 = Vec3::zeros();
        for (i, &ri) in set.iter().enumerate() {
            r2[i] = -self.rows[ri].g.dot(&dz0);
        }
        let l2 = lu.solve(&r2)?;
        let mut dz = dz0;
        for (i, &ri) in set.iter().enumerate() {
            dz += self.rows[ri].g.component_mul(&dinv) * l2[i];
        }
        Some((z, dz))
    }

    /// The candidate of `set` with the cone active: `‖P z(μ)‖ = m` for some `μ > 0`, or `None`
    /// (the cone is not active for this set, or the affine set misses the disk).
    fn on_cone(&self, set: &[usize], l: &SpeedLimit) -> Option<Vec3> {
        let speed = |z: &Vec3| z[l.axes[0]].hypot(z[l.axes[1]]);
        let (z, _) = self.equality(set, 0.0, Some(l))?;
        if speed(&z) <= l.max {
            // Inside at μ = 0: the polyhedral candidate of this set covers it.
            return None;
        }
        if l.max <= 0.0 {
            // A point cone: μ → ∞, beyond what the enumeration certifies.
            return None;
        }
        // φ(μ) = 1/‖P z(μ)‖ − 1/m rises from below 0; bracket its root, then Newton.
        let phi = |z: &Vec3| 1.0 / speed(z).max(f64::MIN_POSITIVE) - 1.0 / l.max;
        let scale = self.w.max().max(1.0);
        let (mut lo, mut hi) = (0.0, scale);
        loop {
            let (z, _) = self.equality(set, hi, Some(l))?;
            if phi(&z) >= 0.0 {
                break;
            }
            lo = hi;
            hi *= 8.0;
            if hi > 1e16 * scale {
                return None;
            }
        }
        let mut mu = 0.5 * (lo + hi);
        let mut last = None;
        for _ in 0..MAX_NEWTON {
            let (z, dz) = self.equality(set, mu, Some(l))?;
            let f = phi(&z);
            let s = speed(&z);
            last = Some(z);
            if f.abs() <= 1e-15 / l.max || hi - lo <= 1e-15 * hi {
                break;
            }
            if f < 0.0 {
                lo = mu;
            } else {
                hi = mu;
            }
            // φ' = −(P z · P dz) / ‖P z‖³.
            let dot = z[l.axes[0]] * dz[l.axes[0]] + z[l.axes[1]] * dz[l.axes[1]];
            let dphi = -dot / (s * s * s);
            let newton = mu - f / dphi;
            mu = if dphi > 0.0 && newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
        }
        // The caller checks the rows and the cone at the solver's tolerance.
        last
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
        let report = |status| SolveReport {
            status,
            iterations: 0,
            backend: Backend::Exact,
        };
        match self.solve(objective, rows) {
            Some(z) => (z, report(SolveStatus::Solved)),
            None => (objective.nominal, report(SolveStatus::PrimalInfeasible)),
        }
    }
}
