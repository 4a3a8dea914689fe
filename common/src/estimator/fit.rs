//! The online fit of the discharge model (5.6) from the voltage trace (docs/estimator.md).
//!
//! Sortie `j` (the discharge since charge `j`) is modelled as
//! `y = V0_j − k_b (1 − e^{−k_e τ}) − s ℓ + ε`, `ε ~ N(0, σ²)`: `τ` is the discharge time
//! since the sortie began, `ℓ` the load (m/s) and `s` the sag (V per m/s). For a fixed `k_e`
//! the model is linear in `θ = (V0_j − v0, k_b, s)`, so the fit keeps, for each `k_e` of a
//! log-spaced grid, the sufficient statistics of that linear regression (variable projection):
//! a sample costs a few multiplications per grid point and the state has a fixed size. With a
//! Gaussian prior on `θ` every grid point has a closed-form evidence `p(y | k_e)`, which gives
//! the posterior over the grid, and a Gaussian posterior of `θ` given `k_e`.
//!
//! Past sorties keep `k_b` and `s` (shared) and drop their own `V0_j` (profiled out, a Schur
//! complement); their evidence is multiplied by a forgetting factor at each new sortie, so an
//! ageing battery is followed.

use serde::{Deserialize, Serialize};

/// The fit's settings (the prior and how fast the past is forgotten).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitPrior {
    /// V, the configured full voltage `V0` (the centre of the prior of every `V0_j`).
    pub v0: f64,
    /// V, the configured `k_b` (centre of its prior).
    pub k_b: f64,
    /// 1/s, the configured `k_e` (centre of the grid).
    pub k_e: f64,
    /// Relative half-width of the `k_e` grid: it spans `[k_e/(1+w), k_e (1+w)]`.
    pub k_e_range: f64,
    /// Relative standard deviation of the prior of `k_b`.
    pub k_b_std: f64,
    /// V, standard deviation of the prior of each sortie's `V0_j`.
    pub v0_std: f64,
    /// V per m/s, standard deviation of the prior of the sag `s` (centred on 0).
    pub sag_std: f64,
    /// V, the noise level assumed before the residuals say otherwise.
    pub noise_std: f64,
    /// V, the least noise level the fit will assume.
    pub noise_floor: f64,
    /// Weight kept by the past sorties' evidence when a new sortie begins, in (0, 1].
    pub forgetting: f64,
    /// Points of the `k_e` grid.
    pub grid_points: usize,
}

/// Pseudo-samples of the noise prior (how many samples `noise_std` is worth).
const NOISE_PRIOR_SAMPLES: f64 = 20.0;

/// One `k_e` of the grid with its sufficient statistics.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Candidate {
    k_e: f64,
    /// `e^{−k_e τ}` at the last sample, and `e^{−k_e dt}` for the last `dt`.
    phi: f64,
    rho: f64,
    /// Current sortie: sums of `g`, `g²`, `g ℓ`, `g y` with `g = φ − 1`.
    s_g: f64,
    s_gg: f64,
    s_gl: f64,
    s_gy: f64,
    /// Past sorties, `V0_j` profiled out: information matrix and vector on `(k_b, s)`.
    p_bb: f64,
    p_bs: f64,
    p_ss: f64,
    p_b: f64,
    p_s: f64,
}

/// Sums of the current sortie that do not depend on `k_e`.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
struct Shared {
    n: f64,
    s_l: f64,
    s_ll: f64,
    s_y: f64,
    s_ly: f64,
    s_yy: f64,
}

/// The posterior at one grid point.
#[derive(Debug, Clone, Copy)]
pub struct GridPoint {
    /// 1/s.
    pub k_e: f64,
    /// Posterior probability of this grid point.
    pub weight: f64,
    /// Posterior mean of `(V0_j − v0, k_b, s)` given `k_e`.
    pub theta: [f64; 3],
    /// Its covariance.
    pub cov: [[f64; 3]; 3],
}

impl GridPoint {
    /// V, posterior mean and standard deviation of the floor `V0_j − k_b` given `k_e`.
    pub fn floor(&self, v0: f64) -> (f64, f64) {
        let c = &self.cov;
        let var = c[0][0] + c[1][1] - 2.0 * c[0][1];
        (v0 + self.theta[0] - self.theta[1], var.max(0.0).sqrt())
    }
}

/// The online discharge fit of one robot.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DischargeFit {
    prior: FitPrior,
    grid: Vec<Candidate>,
    cur: Shared,
    /// Past sorties: profiled residual sum of squares, degrees of freedom, sorties (forgotten).
    past_yy: f64,
    past_dof: f64,
    past_sorties: f64,
    /// Σ (age in charges × forgotten weight) over the past samples.
    past_age: f64,
    /// s, discharge time in the current sortie; `None` before its first sample.
    tau: Option<f64>,
    last_dt: f64,
    /// V², the noise variance the posterior is computed with.
    sigma2: f64,
    /// Samples seen in all sorties (not forgotten).
    samples: u64,
    sorties: u64,
    #[serde(skip)]
    posterior: Vec<GridPoint>,
}

/// 3×3 symmetric positive-definite solve and inverse by Cholesky; `None` if not SPD.
// Triangular index arithmetic reads best as indices.
#[allow(clippy::needless_range_loop)]
fn cholesky3(a: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let mut l = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..=i {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if s.is_nan() || s <= 0.0 {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    Some(l)
}

#[allow(clippy::needless_range_loop)]
fn solve_lower(l: &[[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    let mut x = [0.0; 3];
    for i in 0..3 {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * x[k];
        }
        x[i] = s / l[i][i];
    }
    x
}

#[allow(clippy::needless_range_loop)]
fn solve_upper(l: &[[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    let mut x = [0.0; 3];
    for i in (0..3).rev() {
        let mut s = b[i];
        for k in (i + 1)..3 {
            s -= l[k][i] * x[k];
        }
        x[i] = s / l[i][i];
    }
    x
}

fn spd_solve(l: &[[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    solve_upper(l, solve_lower(l, b))
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl DischargeFit {
    /// A fit that knows only its prior.
    pub fn new(prior: FitPrior) -> Self {
        let n = prior.grid_points.max(3);
        let (lo, hi) = (
            (prior.k_e / (1.0 + prior.k_e_range)).ln(),
            (prior.k_e * (1.0 + prior.k_e_range)).ln(),
        );
        let grid = (0..n)
            .map(|i| Candidate {
                k_e: (lo + (hi - lo) * i as f64 / (n - 1) as f64).exp(),
                phi: 1.0,
                rho: 1.0,
                s_g: 0.0,
                s_gg: 0.0,
                s_gl: 0.0,
                s_gy: 0.0,
                p_bb: 0.0,
                p_bs: 0.0,
                p_ss: 0.0,
                p_b: 0.0,
                p_s: 0.0,
            })
            .collect();
        let mut fit = Self {
            prior,
            grid,
            cur: Shared::default(),
            past_yy: 0.0,
            past_dof: 0.0,
            past_sorties: 0.0,
            past_age: 0.0,
            tau: None,
            last_dt: f64::NAN,
            sigma2: prior.noise_std.powi(2),
            samples: 0,
            sorties: 0,
            posterior: Vec::with_capacity(n),
        };
        fit.refit();
        fit
    }

    pub fn prior(&self) -> &FitPrior {
        &self.prior
    }

    /// The ratio of two neighbouring `k_e` of the grid.
    pub fn grid_ratio(&self) -> f64 {
        match self.grid.as_slice() {
            [a, b, ..] => b.k_e / a.k_e,
            _ => 1.0,
        }
    }

    /// Samples in every sortie so far, and completed sorties.
    pub fn samples(&self) -> u64 {
        self.samples
    }
    pub fn sorties(&self) -> u64 {
        self.sorties
    }

    /// V, the noise standard deviation the posterior assumes.
    pub fn noise_std(&self) -> f64 {
        self.sigma2.sqrt()
    }

    /// Samples in the current sortie.
    pub fn sortie_samples(&self) -> f64 {
        self.cur.n
    }

    /// The mean age, in charges, of the evidence (weighted as the fit weighs it): how many
    /// charges ago, on average, the battery looked like the fit says.
    pub fn evidence_age(&self) -> f64 {
        let w = self.past_dof + self.cur.n;
        if w > 0.0 {
            self.past_age / w
        } else {
            0.0
        }
    }

    /// s, discharge time in the current sortie (0 before its first sample).
    pub fn sortie_time(&self) -> f64 {
        self.tau.unwrap_or(0.0)
    }

    /// Add a sample `y` (V) taken `dt` s of discharge after the previous one, under load `l`
    /// (m/s). The first sample of a sortie has `τ = 0` whatever `dt` is. A non-finite `y`
    /// only advances the discharge time.
    pub fn observe(&mut self, dt: f64, y: f64, l: f64) {
        match self.tau {
            None => {
                self.tau = Some(0.0);
                for c in &mut self.grid {
                    c.phi = 1.0;
                }
            }
            Some(tau) => {
                self.tau = Some(tau + dt);
                let fresh = dt != self.last_dt;
                for c in &mut self.grid {
                    if fresh {
                        c.rho = (-c.k_e * dt).exp();
                    }
                    c.phi *= c.rho;
                }
                self.last_dt = dt;
            }
        }
        if !y.is_finite() {
            return;
        }
        let y = y - self.prior.v0;
        let s = &mut self.cur;
        s.n += 1.0;
        s.s_l += l;
        s.s_ll += l * l;
        s.s_y += y;
        s.s_ly += l * y;
        s.s_yy += y * y;
        for c in &mut self.grid {
            let g = c.phi - 1.0;
            c.s_g += g;
            c.s_gg += g * g;
            c.s_gl += g * l;
            c.s_gy += g * y;
        }
        self.samples += 1;
    }

    /// End the current sortie: its `V0_j` is profiled out, the past is forgotten by the
    /// forgetting factor and this sortie's evidence added to it.
    pub fn end_sortie(&mut self) {
        let s = self.cur;
        if s.n >= 2.0 {
            let lam = self.prior.forgetting;
            for c in &mut self.grid {
                c.p_bb = lam * c.p_bb + (c.s_gg - c.s_g * c.s_g / s.n);
                c.p_bs = lam * c.p_bs + (-c.s_gl + c.s_g * s.s_l / s.n);
                c.p_ss = lam * c.p_ss + (s.s_ll - s.s_l * s.s_l / s.n);
                c.p_b = lam * c.p_b + (c.s_gy - c.s_g * s.s_y / s.n);
                c.p_s = lam * c.p_s + (-s.s_ly + s.s_l * s.s_y / s.n);
            }
            self.past_yy = lam * self.past_yy + (s.s_yy - s.s_y * s.s_y / s.n);
            // Every past sample is one charge older; this sortie's are of age 1.
            self.past_age = lam * (self.past_age + self.past_dof) + (s.n - 1.0);
            self.past_dof = lam * self.past_dof + (s.n - 1.0);
            self.past_sorties = lam * self.past_sorties + 1.0;
            self.sorties += 1;
        }
        self.cur = Shared::default();
        for c in &mut self.grid {
            c.s_g = 0.0;
            c.s_gg = 0.0;
            c.s_gl = 0.0;
            c.s_gy = 0.0;
        }
        self.tau = None;
        self.refit();
    }

    /// Recompute the posterior over the grid from the statistics (and update the noise level
    /// from the residuals of the most probable grid point).
    pub fn refit(&mut self) {
        let p = self.prior;
        let prec = [
            1.0 / p.v0_std.powi(2),
            1.0 / (p.k_b_std * p.k_b).powi(2),
            1.0 / p.sag_std.powi(2),
        ];
        let mu0 = [0.0, p.k_b, 0.0];
        let prior_quad = prec[1] * mu0[1] * mu0[1];
        let s = self.cur;
        let inv_s2 = 1.0 / self.sigma2;
        let yy = s.s_yy + self.past_yy;
        self.posterior.clear();
        let mut best = (f64::NEG_INFINITY, 0usize, 0.0);
        for (i, c) in self.grid.iter().enumerate() {
            let a = [
                [s.n, c.s_g, -s.s_l],
                [c.s_g, c.s_gg + c.p_bb, -c.s_gl + c.p_bs],
                [-s.s_l, -c.s_gl + c.p_bs, s.s_ll + c.p_ss],
            ];
            let r = [s.s_y, c.s_gy + c.p_b, -s.s_ly + c.p_s];
            let mut lam = [[0.0; 3]; 3];
            let mut eta = [0.0; 3];
            for u in 0..3 {
                for v in 0..3 {
                    lam[u][v] = a[u][v] * inv_s2;
                }
                lam[u][u] += prec[u];
                eta[u] = prec[u] * mu0[u] + r[u] * inv_s2;
            }
            let Some(l) = cholesky3(&lam) else {
                continue;
            };
            let theta = spd_solve(&l, eta);
            let log_det: f64 = 2.0 * (0..3).map(|u| l[u][u].ln()).sum::<f64>();
            let q = yy * inv_s2 + prior_quad - dot(eta, theta);
            let log_ev = -0.5 * (q + log_det);
            let mut cov = [[0.0; 3]; 3];
            for u in 0..3 {
                let mut e = [0.0; 3];
                e[u] = 1.0;
                let col = spd_solve(&l, e);
                for v in 0..3 {
                    cov[v][u] = col[v];
                }
            }
            if log_ev > best.0 {
                // Residual sum of squares at θ (without the prior).
                let mut a_theta = [0.0; 3];
                for u in 0..3 {
                    a_theta[u] = dot(a[u], theta);
                }
                let sse = yy - 2.0 * dot(theta, r) + dot(theta, a_theta);
                best = (log_ev, i, sse);
            }
            self.posterior.push(GridPoint {
                k_e: c.k_e,
                weight: log_ev,
                theta,
                cov,
            });
        }
        let max = best.0;
        let total: f64 = self
            .posterior
            .iter_mut()
            .map(|g| {
                g.weight = (g.weight - max).exp();
                g.weight
            })
            .sum();
        for g in &mut self.posterior {
            g.weight /= total;
        }
        // The noise level: the prior's pseudo-samples plus the residuals.
        let dof = (s.n + self.past_dof - 3.0).max(0.0);
        let s2 = (NOISE_PRIOR_SAMPLES * p.noise_std.powi(2) + best.2.max(0.0))
            / (NOISE_PRIOR_SAMPLES + dof);
        self.sigma2 = s2.max(p.noise_floor.powi(2));
    }

    /// The posterior over the grid, in increasing `k_e` (as of the last [`Self::refit`]).
    pub fn posterior(&self) -> &[GridPoint] {
        &self.posterior
    }

    /// The most probable grid point.
    pub fn map(&self) -> Option<&GridPoint> {
        self.posterior
            .iter()
            .max_by(|a, b| a.weight.total_cmp(&b.weight))
    }

    /// First and last index of the grid points inside the central credible interval of mass
    /// `mass` (`None` before any posterior).
    pub fn credible(&self, mass: f64) -> Option<(usize, usize)> {
        let tail = 0.5 * (1.0 - mass);
        let n = self.posterior.len();
        if n == 0 {
            return None;
        }
        let mut cum = 0.0;
        let mut lo = 0;
        for (i, g) in self.posterior.iter().enumerate() {
            cum += g.weight;
            if cum > tail {
                lo = i;
                break;
            }
        }
        let mut cum = 0.0;
        let mut hi = n - 1;
        for (i, g) in self.posterior.iter().enumerate().rev() {
            cum += g.weight;
            if cum > tail {
                hi = i;
                break;
            }
        }
        Some((lo, hi.max(lo)))
    }

    /// Posterior mean of `k_e` (1/s) and its standard deviation.
    pub fn k_e_mean(&self) -> (f64, f64) {
        let m: f64 = self.posterior.iter().map(|g| g.weight * g.k_e).sum();
        let v: f64 = self
            .posterior
            .iter()
            .map(|g| g.weight * (g.k_e - m).powi(2))
            .sum();
        (m, v.sqrt())
    }

    /// Whether the posterior piles up at an end of the grid (the truth may lie outside it).
    pub fn at_edge(&self, mass: f64) -> bool {
        let n = self.posterior.len();
        self.credible(mass)
            .is_some_and(|(lo, hi)| lo == 0 || hi == n - 1)
            && self.posterior_is_informed()
    }

    /// True once the data, not the prior, shape the posterior over the grid.
    fn posterior_is_informed(&self) -> bool {
        let n = self.posterior.len() as f64;
        let max = self
            .posterior
            .iter()
            .map(|g| g.weight)
            .fold(0.0_f64, f64::max);
        max > 4.0 / n
    }
}
