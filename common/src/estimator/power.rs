//! FW2's power model (6.5), `P(v) = m0 + m1 v + m2 v²`, fitted online from the power the
//! robot reports (thesis §8.3, future work 2), and Lemma 12 re-checked with the fit.
//!
//! The model is linear in `θ = (m0, m1, m2)`, so the fit is a Bayesian linear regression on the
//! features `x = (1, v, v²)`: a Gaussian prior centred on the configured model (standard
//! deviation `prior_share` of each coefficient), exponentially forgotten sufficient statistics
//! (`memory_s`: a pack that ages or a payload that changes is followed), and the noise level
//! from the residuals. The posterior is closed-form:
//!
//! ```text
//! Λ = Σ w x xᵀ / σ² + Λ0,   θ̂ = Λ⁻¹ (Σ w x y / σ² + Λ0 θ0),   Cov θ = Λ⁻¹
//! σ² = (Σ w (y − xᵀθ̂)² + ν0 σ0²) / (Σ w + ν0)
//! ```
//!
//! Lemma 12 asks `v_r ≤ v* = sqrt(m0/m2) ≤ u_max`. With the fit, `ln v* = ½ (ln m0 − ln m2)`
//! has variance `¼ (Σ00/m0² + Σ22/m2² − 2 Σ02/(m0 m2))` (first order), which gives a credible
//! interval `[v*_lo, v*_hi]`: the lemma **holds** if `v_r ≤ v*_lo` and `v*_hi ≤ u_max`, is
//! **broken** if `v_r > v*_hi` or `v*_lo > u_max`, and is unsure in between (or before
//! `min_samples`). The return's price per metre `P(v_r)/v_r` (6.15) is checked the same way:
//! a configured price below the fit's lower bound means the reserve is priced low.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::check::{non_negative, positive, ValueError};
use crate::power::PowerModel;

/// Pseudo-samples of the noise prior.
const NOISE_PSEUDO_SAMPLES: f64 = 20.0;

/// Settings of the power fit (`[power_fit]` in the agent's config).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PowerFitSettings {
    /// Fit the power model from the telemetry's `power`. Default false.
    pub enabled: bool,
    /// Prior standard deviation of each coefficient, as a share of its configured value.
    /// Default 0.5.
    pub prior_share: f64,
    /// s, the time constant of forgetting. Default 1800.
    pub memory_s: f64,
    /// W, the noise assumed before the residuals say otherwise. Default 5.
    pub noise_w: f64,
    /// Samples before a verdict on Lemma 12. Default 200.
    pub min_samples: u64,
    /// Standard deviations in the credible bounds. Default 2.58.
    pub bound_sigmas: f64,
    /// rad/s, samples of a unicycle turning faster than this are left out ((6.5) has no
    /// turning term). Default 0.1.
    pub max_turn_rate: f64,
}

impl Default for PowerFitSettings {
    fn default() -> Self {
        Self {
            enabled: false,
            prior_share: 0.5,
            memory_s: 1800.0,
            noise_w: 5.0,
            min_samples: 200,
            bound_sigmas: 2.58,
            max_turn_rate: 0.1,
        }
    }
}

impl PowerFitSettings {
    /// Check every setting; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ValueError> {
        positive("power_fit.prior_share", self.prior_share)?;
        positive("power_fit.memory_s", self.memory_s)?;
        positive("power_fit.noise_w", self.noise_w)?;
        non_negative("power_fit.bound_sigmas", self.bound_sigmas)?;
        positive("power_fit.max_turn_rate", self.max_turn_rate)?;
        Ok(())
    }
}

/// Why a sample was left out; [`PowerSkip::as_str`] is its counter name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PowerSkip {
    /// Speed, power or the interval was not finite, or negative.
    Implausible,
    /// A unicycle turning faster than `max_turn_rate`.
    Turning,
}

impl PowerSkip {
    pub fn as_str(self) -> &'static str {
        match self {
            PowerSkip::Implausible => "implausible",
            PowerSkip::Turning => "turning",
        }
    }
}

/// Lemma 12 with the fitted model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Lemma12 {
    /// `v_r ≤ v*_lo` and `v*_hi ≤ u_max`.
    Holds,
    /// Too few samples, or the credible interval straddles a limit.
    Unsure,
    /// `v_r > v*_hi` (the return cannot be sustained) or `v*_lo > u_max`.
    Broken,
}

/// What the fit says, for the status feed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PowerReport {
    pub configured: PowerModel,
    /// The posterior mean (each coefficient kept positive).
    pub fitted: PowerModel,
    /// Standard deviations of `(m0, m1, m2)`.
    pub std: [f64; 3],
    /// W, the noise level.
    pub noise_w: f64,
    pub samples: u64,
    pub skipped_implausible: u64,
    pub skipped_turning: u64,
    /// m/s, `sqrt(m0/m2)` of the fit and its credible bounds.
    pub v_star: f64,
    pub v_star_bounds: [f64; 2],
    /// J/m, `P(v_r)/v_r` configured, fitted, and the fit's credible bounds.
    pub per_metre_configured: f64,
    pub per_metre: f64,
    pub per_metre_bounds: [f64; 2],
    pub lemma_12: Lemma12,
    /// The configured price per metre is below the fit's lower bound: the return reserve is
    /// priced low.
    pub underpriced: bool,
}

/// The online fit of (6.5).
#[derive(Debug, Clone)]
pub struct PowerFit {
    settings: PowerFitSettings,
    prior: PowerModel,
    /// Forgotten sums: `Σ w x xᵀ`, `Σ w x y`, `Σ w y²`, `Σ w`.
    sxx: Matrix3<f64>,
    sxy: Vector3<f64>,
    syy: f64,
    weight: f64,
    samples: u64,
    skipped: [u64; 2],
}

impl PowerFit {
    /// A fit with the configured model as its prior.
    pub fn new(prior: PowerModel, settings: PowerFitSettings) -> Result<Self, ValueError> {
        settings.validate()?;
        Ok(Self {
            settings,
            prior,
            sxx: Matrix3::zeros(),
            sxy: Vector3::zeros(),
            syy: 0.0,
            weight: 0.0,
            samples: 0,
            skipped: [0; 2],
        })
    }

    pub fn settings(&self) -> &PowerFitSettings {
        &self.settings
    }

    /// One sample: `dt` s since the last, the speed commanded over it (m/s), the turn rate
    /// (rad/s, unicycles) and the power reported (W).
    pub fn observe(
        &mut self,
        dt: f64,
        speed: f64,
        turn_rate: Option<f64>,
        power: f64,
    ) -> Result<(), PowerSkip> {
        let plausible = [dt, speed, power]
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0)
            && turn_rate.is_none_or(f64::is_finite);
        if !plausible {
            self.skipped[0] += 1;
            return Err(PowerSkip::Implausible);
        }
        if turn_rate.is_some_and(|w| w.abs() > self.settings.max_turn_rate) {
            self.skipped[1] += 1;
            return Err(PowerSkip::Turning);
        }
        let keep = (-dt / self.settings.memory_s).exp();
        let x = Vector3::new(1.0, speed, speed * speed);
        self.sxx = self.sxx * keep + x * x.transpose();
        self.sxy = self.sxy * keep + x * power;
        self.syy = self.syy * keep + power * power;
        self.weight = self.weight * keep + 1.0;
        self.samples += 1;
        Ok(())
    }

    fn prior_mean(&self) -> Vector3<f64> {
        Vector3::new(self.prior.m0, self.prior.m1, self.prior.m2)
    }

    fn prior_precision(&self) -> Matrix3<f64> {
        let m = self.prior_mean();
        let sd = m * self.settings.prior_share;
        Matrix3::from_diagonal(&sd.map(|s| 1.0 / (s * s)))
    }

    /// Posterior mean, covariance and noise variance.
    fn posterior(&self) -> (Vector3<f64>, Matrix3<f64>, f64) {
        let (l0, m0) = (self.prior_precision(), self.prior_mean());
        let s0 = self.settings.noise_w * self.settings.noise_w;
        let mut var = s0;
        let mut theta = m0;
        let mut cov = l0.try_inverse().unwrap_or_else(Matrix3::zeros);
        // The mean depends on σ², σ² on the residuals of the mean: a few rounds settle it.
        for _ in 0..3 {
            let lam = self.sxx / var + l0;
            let Some(inv) = lam.try_inverse() else {
                break;
            };
            theta = inv * (self.sxy / var + l0 * m0);
            cov = inv;
            let rss = (self.syy - 2.0 * theta.dot(&self.sxy)
                + (theta.transpose() * self.sxx * theta)[0])
                .max(0.0);
            var = (rss + NOISE_PSEUDO_SAMPLES * s0) / (self.weight + NOISE_PSEUDO_SAMPLES);
        }
        (theta, cov, var)
    }

    /// The fitted model (the posterior mean, each coefficient kept positive).
    pub fn model(&self) -> PowerModel {
        let (theta, _, _) = self.posterior();
        self.positive(theta)
    }

    fn positive(&self, theta: Vector3<f64>) -> PowerModel {
        let floor = self.prior_mean() * 1e-6;
        PowerModel {
            m0: theta[0].max(floor[0]),
            m1: theta[1].max(floor[1]),
            m2: theta[2].max(floor[2]),
        }
    }

    /// The fit's figures and Lemma 12 at return speed `v_r` under speed limit `u_max`.
    pub fn report(&self, v_r: f64, u_max: f64) -> PowerReport {
        let (theta, cov, var) = self.posterior();
        let fitted = self.positive(theta);
        let k = self.settings.bound_sigmas;
        let (m0, m2) = (fitted.m0, fitted.m2);
        let v_star = (m0 / m2).sqrt();
        let var_ln = 0.25
            * (cov[(0, 0)] / (m0 * m0) + cov[(2, 2)] / (m2 * m2) - 2.0 * cov[(0, 2)] / (m0 * m2));
        let spread = (k * var_ln.max(0.0).sqrt()).exp();
        let v_star_bounds = [v_star / spread, v_star * spread];
        let x = Vector3::new(1.0, v_r, v_r * v_r);
        let per_metre = fitted.power(v_r) / v_r;
        let sd_pm = (x.transpose() * cov * x)[0].max(0.0).sqrt() / v_r;
        let per_metre_bounds = [per_metre - k * sd_pm, per_metre + k * sd_pm];
        let per_metre_configured = self.prior.per_metre(v_r);
        let ready = self.samples >= self.settings.min_samples;
        let lemma_12 = if !ready {
            Lemma12::Unsure
        } else if v_r > v_star_bounds[1] || v_star_bounds[0] > u_max {
            Lemma12::Broken
        } else if v_r <= v_star_bounds[0] && v_star_bounds[1] <= u_max {
            Lemma12::Holds
        } else {
            Lemma12::Unsure
        };
        PowerReport {
            configured: self.prior,
            fitted,
            std: [0, 1, 2].map(|i| cov[(i, i)].max(0.0).sqrt()),
            noise_w: var.sqrt(),
            samples: self.samples,
            skipped_implausible: self.skipped[0],
            skipped_turning: self.skipped[1],
            v_star,
            v_star_bounds,
            per_metre_configured,
            per_metre,
            per_metre_bounds,
            lemma_12,
            underpriced: ready && per_metre_configured < per_metre_bounds[0],
        }
    }
}
