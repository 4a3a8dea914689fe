//! The online battery estimator (thesis §8.3, future work 1): the discharge model (5.6) of
//! each robot is fitted from its own voltage trace, and the agent steps with the conservative
//! side of the fit's credible set and with a filtered lower bound on the voltage.
//!
//! * [`fit::DischargeFit`]: the posterior of `(k_e, k_b, V0_j, s)` over a `k_e` grid.
//! * [`filter::VoltageLevel`]: the voltage estimate and its standard deviation.
//! * [`BatteryEstimator`]: both, the sortie bookkeeping, the conservative model and the report.
//!
//! The derivation and the defaults' noise tolerance are in docs/estimator.md.

pub mod filter;
pub mod fit;
pub mod power;

#[cfg(test)]
mod power_tests;
#[cfg(test)]
mod tests;

use serde::{Deserialize, Serialize};

use crate::agent::Reserve;
use crate::battery::{BatteryError, ExponentialBattery};
use crate::check::{non_negative, positive, require, ValueError};
use filter::{Correction, VoltageLevel};
use fit::{DischargeFit, FitPrior};

/// V, the conservative model's floor stays at least this far below `V_lb`, so that every
/// arrival time is finite.
pub const FLOOR_GUARD: f64 = 0.02;

/// V/s, the least standard deviation of the slope prior of the voltage's local fit.
pub const SLOPE_SD_FLOOR: f64 = 2e-5;

/// The largest `spacing_guard` (a fifth of `δ_t`; more is a different `δ_t`).
pub const MAX_SPACING_GUARD: f64 = 0.2;

/// Version of the persisted state's layout.
pub const STATE_VERSION: u32 = 1;

/// The estimator's settings (`[estimator]` in the agent's config and in scenario files).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorSettings {
    /// Fit the model online and step with its conservative side. Default false.
    pub enabled: bool,
    /// Relative half-width of the `k_e` grid around the configured `k_e`. Default 0.3.
    pub k_e_range: f64,
    /// Relative standard deviation of the prior of `k_b`. Default 0.15.
    pub k_b_std: f64,
    /// V, prior standard deviation of each charge's `V0`. Default 0.1.
    pub v0_std: f64,
    /// V per m/s, prior standard deviation of the load sag. Default 0.2.
    pub sag_std: f64,
    /// V, noise assumed before the residuals say otherwise. Default 0.02.
    pub noise_std: f64,
    /// V, the least noise the fit assumes. Default 0.001.
    pub noise_floor: f64,
    /// Weight the past charges keep at each new charge, in (0, 1]. Default 0.5.
    pub forgetting: f64,
    /// Points of the `k_e` grid, 9..=401. Default 81.
    pub grid_points: usize,
    /// Mass of the credible interval of `k_e` the conservative model is taken from. Default 0.99.
    pub credible_mass: f64,
    /// Standard deviations in the bounds on the floor, the sag and the voltage. Default 2.58.
    pub bound_sigmas: f64,
    /// s, the discount time of the voltage's local fit. Default 10.
    pub window_s: f64,
    /// The voltage fit's outlier gate, in standard deviations. Default 5.
    pub gate_sigmas: f64,
    /// Relative growth of `k_e` per charge the conservative model allows for, times the mean
    /// age of the evidence in charges (an ageing battery discharges faster than its past).
    /// Default 0.005.
    pub ageing_allowance: f64,
    /// Samples between two refits of the posterior. Default 10.
    pub refit_every: u32,
    /// Share of `δ_t` added to the separation the pairwise barriers keep while the fit is in
    /// use: fitted arrival times are predictions, and their error over `δ_t` (and the lag of
    /// the barriers behind models that keep moving) would otherwise come off the separation.
    /// Default 0.015.
    pub spacing_guard: f64,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        Self {
            enabled: false,
            k_e_range: 0.3,
            k_b_std: 0.15,
            v0_std: 0.1,
            sag_std: 0.2,
            noise_std: 0.02,
            noise_floor: 0.001,
            forgetting: 0.5,
            grid_points: 81,
            credible_mass: 0.99,
            bound_sigmas: 2.58,
            window_s: 30.0,
            gate_sigmas: 5.0,
            ageing_allowance: 0.005,
            refit_every: 10,
            spacing_guard: 0.015,
        }
    }
}

impl EstimatorSettings {
    /// Check every setting; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ValueError> {
        require(
            "estimator.k_e_range",
            self.k_e_range,
            self.k_e_range > 0.0 && self.k_e_range <= 2.0,
            "must lie in (0, 2]",
        )?;
        positive("estimator.k_b_std", self.k_b_std)?;
        positive("estimator.v0_std", self.v0_std)?;
        positive("estimator.sag_std", self.sag_std)?;
        positive("estimator.noise_floor", self.noise_floor)?;
        require(
            "estimator.noise_std",
            self.noise_std,
            self.noise_std >= self.noise_floor,
            "must be at least noise_floor",
        )?;
        require(
            "estimator.forgetting",
            self.forgetting,
            self.forgetting > 0.0 && self.forgetting <= 1.0,
            "must lie in (0, 1]",
        )?;
        let g = self.grid_points as f64;
        require(
            "estimator.grid_points",
            g,
            (9..=401).contains(&self.grid_points),
            "must lie in 9..=401",
        )?;
        require(
            "estimator.credible_mass",
            self.credible_mass,
            self.credible_mass > 0.5 && self.credible_mass < 1.0,
            "must lie in (0.5, 1)",
        )?;
        non_negative("estimator.bound_sigmas", self.bound_sigmas)?;
        positive("estimator.window_s", self.window_s)?;
        require(
            "estimator.gate_sigmas",
            self.gate_sigmas,
            self.gate_sigmas >= 2.0,
            "must be >= 2",
        )?;
        non_negative("estimator.ageing_allowance", self.ageing_allowance)?;
        require(
            "estimator.spacing_guard",
            self.spacing_guard,
            (0.0..=MAX_SPACING_GUARD).contains(&self.spacing_guard),
            "must lie in [0, 0.2]",
        )?;
        let r = f64::from(self.refit_every);
        require(
            "estimator.refit_every",
            r,
            self.refit_every >= 1,
            "must be >= 1",
        )?;
        Ok(())
    }

    fn prior(&self, configured: &ExponentialBattery) -> FitPrior {
        FitPrior {
            v0: configured.v0(),
            k_b: configured.k_b(),
            k_e: configured.k_e(),
            k_e_range: self.k_e_range,
            k_b_std: self.k_b_std,
            v0_std: self.v0_std,
            sag_std: self.sag_std,
            noise_std: self.noise_std,
            noise_floor: self.noise_floor,
            forgetting: self.forgetting,
            grid_points: self.grid_points,
        }
    }
}

/// What the agent steps with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// V, the voltage to step with: while discharging, the estimate `V̂` of the local fit.
    pub voltage: f64,
    /// The model arrival times are predicted (and gossiped) with: the fit's posterior mean.
    pub model: ExponentialBattery,
    /// The energy row's model (the fit's conservative side) and voltage margin `z sd(V̂)`.
    pub reserve: Reserve,
}

/// Counters of what the estimator refused or corrected.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EstimatorCounters {
    pub samples: u64,
    pub low_outliers: u64,
    pub high_refused: u64,
    pub restarts: u64,
    /// Non-finite measurements, loads or periods (ignored).
    pub invalid: u64,
}

/// The fit as reported in the agent's status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimatorReport {
    /// The configured model `{v0, k_b, k_e}`.
    pub configured: crate::battery::BatterySettings,
    /// The posterior-mean model arrival times are predicted with.
    pub fitted: crate::battery::BatterySettings,
    /// The conservative model of the energy row.
    pub conservative: crate::battery::BatterySettings,
    /// 1/s, posterior mean and standard deviation of `k_e`, and its credible interval.
    pub k_e: f64,
    pub k_e_std: f64,
    pub k_e_interval: [f64; 2],
    /// V, the most probable grid point's `k_b`, floor `V0_j − k_b` and sag (V per m/s).
    pub k_b: f64,
    pub floor: f64,
    pub sag: f64,
    /// V, the noise level of the residuals.
    pub noise_std: f64,
    /// V, the filtered voltage, its standard deviation, and the bound the agent uses.
    pub voltage: Option<f64>,
    pub voltage_std: Option<f64>,
    pub voltage_bound: Option<f64>,
    /// Samples and completed charges in the fit.
    pub samples: u64,
    pub charges: u64,
    /// The posterior piles up at an end of the grid: the battery may be outside the prior.
    pub at_edge: bool,
    pub counters: EstimatorCounters,
}

/// The persisted fit (the systemd unit's state directory).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EstimatorState {
    pub version: u32,
    pub fit: DischargeFit,
}

/// Why a persisted fit was not used.
#[derive(Debug, thiserror::Error)]
pub enum RestoreError {
    #[error("the saved estimator state does not parse: {0}")]
    Parse(#[from] serde_json::Error),
    #[error("the saved estimator state has version {found}, this build reads {STATE_VERSION}")]
    Version { found: u32 },
    #[error("the saved estimator state was fitted with another prior (configuration changed)")]
    PriorChanged,
}

/// The online estimator of one robot's battery.
#[derive(Debug, Clone)]
pub struct BatteryEstimator {
    settings: EstimatorSettings,
    configured: ExponentialBattery,
    v_lb: f64,
    fit: DischargeFit,
    filter: VoltageLevel,
    best: ExponentialBattery,
    conservative: ExponentialBattery,
    discharging: bool,
    since_refit: u32,
    /// V, the last estimate and its margin.
    last: Option<(f64, f64)>,
    pub counters: EstimatorCounters,
}

impl BatteryEstimator {
    /// An estimator that knows only the configured model and the prior.
    pub fn new(
        settings: EstimatorSettings,
        configured: ExponentialBattery,
        v_lb: f64,
    ) -> Result<Self, BatteryError> {
        configured.check_lower_bound(v_lb)?;
        Ok(Self::with_fit(
            settings,
            configured,
            v_lb,
            DischargeFit::new(settings.prior(&configured)),
        ))
    }

    fn with_fit(
        settings: EstimatorSettings,
        configured: ExponentialBattery,
        v_lb: f64,
        fit: DischargeFit,
    ) -> Self {
        let mut e = Self {
            settings,
            configured,
            v_lb,
            fit,
            filter: VoltageLevel::default(),
            best: configured,
            conservative: configured,
            discharging: false,
            since_refit: 0,
            last: None,
            counters: EstimatorCounters::default(),
        };
        e.update_models(configured.v0());
        e
    }

    /// An estimator resumed from a saved state; the interrupted charge's sortie is closed.
    pub fn restore(
        settings: EstimatorSettings,
        configured: ExponentialBattery,
        v_lb: f64,
        saved: &str,
    ) -> Result<Self, RestoreError> {
        let state: EstimatorState = serde_json::from_str(saved)?;
        if state.version != STATE_VERSION {
            return Err(RestoreError::Version {
                found: state.version,
            });
        }
        if *state.fit.prior() != settings.prior(&configured) {
            return Err(RestoreError::PriorChanged);
        }
        let mut fit = state.fit;
        fit.end_sortie();
        Ok(Self::with_fit(settings, configured, v_lb, fit))
    }

    /// The state to persist.
    pub fn save(&self) -> String {
        let state = EstimatorState {
            version: STATE_VERSION,
            fit: self.fit.clone(),
        };
        serde_json::to_string(&state).expect("the fit serialises")
    }

    pub fn settings(&self) -> &EstimatorSettings {
        &self.settings
    }

    pub fn fit(&self) -> &DischargeFit {
        &self.fit
    }

    /// The posterior-mean model (arrival times).
    pub fn model(&self) -> ExponentialBattery {
        self.best
    }

    /// The conservative model (the energy row).
    pub fn reserve(&self) -> ExponentialBattery {
        self.conservative
    }

    fn reading(&self, voltage: f64, voltage_margin: f64, measured: Option<f64>) -> Reading {
        Reading {
            voltage,
            model: self.best,
            reserve: Reserve {
                battery: self.conservative,
                voltage_margin,
                measured,
            },
        }
    }

    fn update_models(&mut self, v_now: f64) {
        self.conservative = self.pick_conservative(v_now);
        self.best = self.pick_mean();
    }

    /// The posterior mean of `k_e` and of the floor; the configured `V0`.
    fn pick_mean(&self) -> ExponentialBattery {
        let v0 = self.configured.v0();
        let post = self.fit.posterior();
        let (k_e, _) = self.fit.k_e_mean();
        // Aged forward like the conservative side: the evidence is on average this many
        // charges old, and the pack has been ageing since (docs/estimator.md).
        let k_e = k_e * (1.0 + self.ageing_growth());
        let floor: f64 = post.iter().map(|g| g.weight * g.floor(v0).0).sum();
        let floor = floor.min(self.v_lb - FLOOR_GUARD);
        ExponentialBattery::new(v0, v0 - floor, k_e).unwrap_or(self.configured)
    }

    /// One sample: `measured` V under load `load` (m/s, the speed the robot moves at), `dt`
    /// s after the previous one; `discharging` is false while the robot is at the station.
    pub fn observe(&mut self, dt: f64, measured: f64, load: f64, discharging: bool) -> Reading {
        if !discharging {
            if self.discharging {
                self.fit.end_sortie();
                self.filter.reset();
                self.since_refit = 0;
                self.update_models(self.configured.v0());
            }
            self.discharging = false;
            self.last = None;
            return self.reading(measured, 0.0, Some(measured));
        }
        self.discharging = true;
        if !(measured.is_finite() && load.is_finite() && dt.is_finite() && dt >= 0.0) {
            self.counters.invalid += 1;
            let (v, margin) = self.last.unwrap_or((measured, 0.0));
            return self.reading(v, margin, None);
        }
        let load = load.abs();
        self.counters.samples += 1;
        let ((floor, k_e), sag_c) = self.mean_model();
        let z = measured + sag_c * load;
        let r = self.fit.noise_std().powi(2);
        let v_now = self.filter.estimate().map_or(z, |(v, _)| v);
        let slope = self.slope_prior(v_now, floor, k_e);
        let s = &self.settings;
        let correction = self.filter.step(dt, z, r, slope, s.window_s, s.gate_sigmas);
        match correction {
            Correction::Accepted => {}
            Correction::LowOutlier => self.counters.low_outliers += 1,
            Correction::HighRefused => self.counters.high_refused += 1,
            Correction::Restarted => self.counters.restarts += 1,
        }
        // Only what the voltage fit accepts reaches the model fit (a refused spike would
        // inflate its noise level; a restart is a new level, not a sample of the old curve).
        // A refused sample still advances the discharge time.
        let y = if correction == Correction::Accepted {
            measured
        } else {
            f64::NAN
        };
        self.fit.observe(dt, y, load);
        self.since_refit += 1;
        if self.since_refit >= self.settings.refit_every {
            self.since_refit = 0;
            self.fit.refit();
            let v_now = self.filter.estimate().map_or(measured, |(v, _)| v);
            self.update_models(v_now);
        }
        let (v, sd) = self.filter.estimate().expect("the filter has a state");
        let margin = self.settings.bound_sigmas * sd;
        self.last = Some((v, margin));
        self.reading(v, margin, Some(measured))
    }

    /// How much faster (relative) than its evidence says the pack is assumed to discharge
    /// now: `ageing_allowance ×` the mean age of the evidence in charges.
    fn ageing_growth(&self) -> f64 {
        self.settings.ageing_allowance * self.fit.evidence_age()
    }

    /// Whether the posterior piles up at an end of the `k_e` grid (the battery may lie outside
    /// the prior: the alarm `battery_out_of_range`).
    pub fn at_edge(&self) -> bool {
        self.fit.at_edge(self.settings.credible_mass)
    }

    /// The prior `(mean, sd)` of `dV/dt` at `v_now` from the model: `−k_e (V − floor)`, its
    /// spread from the posterior's of `k_e` and of the floor, the ageing the conservative
    /// model allows for, and [`SLOPE_SD_FLOOR`] for what the model does not describe.
    fn slope_prior(&self, v_now: f64, floor: f64, k_e: f64) -> (f64, f64) {
        let above = (v_now - floor).max(0.0);
        let rate = -k_e * above;
        let (k_mean, k_sd) = self.fit.k_e_mean();
        let floor_sd = self
            .fit
            .map()
            .map_or(f64::INFINITY, |g| g.cov[1][1].max(0.0).sqrt());
        let ageing = self.ageing_growth() * k_mean;
        let sd = (above * (k_sd + ageing)).hypot(k_e * floor_sd) + SLOPE_SD_FLOOR;
        if sd.is_finite() {
            (rate, sd)
        } else {
            (rate, rate.abs() + 1e-4)
        }
    }

    /// The most probable model `(floor, k_e)` and the lower bound of the sag, for the voltage.
    fn mean_model(&self) -> ((f64, f64), f64) {
        let Some(g) = self.fit.map() else {
            return ((self.configured.floor(), self.configured.k_e()), 0.0);
        };
        let (floor, _) = g.floor(self.configured.v0());
        let sag_sd = g.cov[2][2].max(0.0).sqrt();
        let sag = (g.theta[2] - self.settings.bound_sigmas * sag_sd).max(0.0);
        ((floor, g.k_e), sag)
    }

    /// The conservative model: over the credible interval of `k_e`, each grid point with its
    /// floor lowered by `bound_sigmas` standard deviations, the one that reaches `V_lb` first
    /// from `v_now`. Its `V0` is the configured one.
    fn pick_conservative(&self, v_now: f64) -> ExponentialBattery {
        let v0 = self.configured.v0();
        let v_lb = self.v_lb;
        let v_ref = v_now.max(v_lb + 0.01);
        let z = self.settings.bound_sigmas;
        let post = self.fit.posterior();
        let ageing = 1.0 + self.ageing_growth();
        let mut best: Option<(f64, f64, f64)> = None;
        // One grid point more on each side: the posterior of a long trace can collapse onto
        // the grid point nearest the truth, which may lie half a step away.
        let (lo, hi) = self
            .fit
            .credible(self.settings.credible_mass)
            .unwrap_or((0, post.len().saturating_sub(1)));
        let (lo, hi) = (
            lo.saturating_sub(1),
            (hi + 1).min(post.len().saturating_sub(1)),
        );
        for g in post.get(lo..=hi).unwrap_or(&[]) {
            // The floor's uncertainty given the voltage now is that of k_b: the present
            // charge's V0 is pinned by its own samples (or is the configured one).
            let (mu, _) = g.floor(v0);
            let sd = g.cov[1][1].max(0.0).sqrt();
            let floor = (mu - z * sd).min(v_lb - FLOOR_GUARD);
            let k_e = g.k_e * ageing;
            let t = ((v_ref - floor) / (v_lb - floor)).ln() / k_e;
            if best.is_none_or(|(bt, _, _)| t < bt) {
                best = Some((t, floor, k_e));
            }
        }
        best.and_then(|(_, floor, k_e)| ExponentialBattery::new(v0, v0 - floor, k_e).ok())
            .unwrap_or(self.configured)
    }

    /// The report for the agent's status.
    pub fn report(&self) -> EstimatorReport {
        let (k_e, k_e_std) = self.fit.k_e_mean();
        let post = self.fit.posterior();
        // From the lower edge of the lowest grid cell to the upper edge of the highest.
        let half = self.fit.grid_ratio().sqrt();
        let range = self.fit.credible(self.settings.credible_mass);
        let interval = match range.and_then(|(lo, hi)| Some((post.get(lo)?, post.get(hi)?))) {
            Some((a, b)) => [a.k_e / half, b.k_e * half],
            None => [f64::NAN, f64::NAN],
        };
        let (k_b, floor, sag) = self.fit.map().map_or((f64::NAN, f64::NAN, f64::NAN), |g| {
            (g.theta[1], g.floor(self.configured.v0()).0, g.theta[2])
        });
        let est = self.filter.estimate();
        EstimatorReport {
            configured: self.configured.into(),
            fitted: self.best.into(),
            conservative: self.conservative.into(),
            k_e,
            k_e_std,
            k_e_interval: interval,
            k_b,
            floor,
            sag,
            noise_std: self.fit.noise_std(),
            voltage: est.map(|e| e.0),
            voltage_std: est.map(|e| e.1),
            voltage_bound: self.last.map(|(v, m)| v - m),
            samples: self.fit.samples(),
            charges: self.fit.sorties(),
            at_edge: self.at_edge(),
            counters: self.counters,
        }
    }
}
