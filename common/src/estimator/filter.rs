//! The voltage the agent steps with: a discounted local linear fit `y ≈ a + b (t − now)` of the
//! recent (sag-corrected) measurements, weights `e^{−(now − t)/window}`, with a weak prior on
//! the slope `b` from the fitted model. The level `a` needs no model beyond local linearity,
//! so an error of the model cannot bias it; the agent steps with the lower bound
//! `a − z sd(a)`, so noise neither makes the energy row chatter nor eats the margin.

use serde::{Deserialize, Serialize};

/// Consecutive measurements far below the estimate that re-start the fit there: a real drop
/// (a failing cell) is believed after this many, a single low spike is not.
pub const LOW_RUN: u32 = 3;
/// Consecutive measurements far above the estimate that re-start the fit there.
pub const HIGH_RUN: u32 = 50;

/// What became of one measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Correction {
    /// Within the gate.
    Accepted,
    /// Far below the estimate: used (it can only lower the estimate).
    LowOutlier,
    /// Far above the estimate: refused (a reading may raise the estimate only slowly).
    HighRefused,
    /// The fit re-started at the measurement after a run of outliers.
    Restarted,
}

/// Discounted sums `Σ w s^p` and `Σ w y s^p` (`s = t − now`), and `Σ w² s^p`.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
struct Sums {
    m0: f64,
    m1: f64,
    m2: f64,
    my: f64,
    mys: f64,
    n0: f64,
    n1: f64,
    n2: f64,
}

impl Sums {
    /// Move `now` forward by `dt` with discount `d` (`d²` for the squared weights).
    fn advance(&mut self, dt: f64, d: f64) {
        let (m0, m1, m2) = (self.m0, self.m1, self.m2);
        self.m2 = d * (m2 - 2.0 * dt * m1 + dt * dt * m0);
        self.m1 = d * (m1 - dt * m0);
        self.m0 = d * m0;
        self.mys = d * (self.mys - dt * self.my);
        self.my *= d;
        let (n0, n1, n2) = (self.n0, self.n1, self.n2);
        let d2 = d * d;
        self.n2 = d2 * (n2 - 2.0 * dt * n1 + dt * dt * n0);
        self.n1 = d2 * (n1 - dt * n0);
        self.n0 = d2 * n0;
    }

    fn add(&mut self, y: f64) {
        self.m0 += 1.0;
        self.my += y;
        self.n0 += 1.0;
    }

    /// The level `a` at `now` and its variance, for noise variance `r` and the slope prior
    /// `(b0, sd_b0)`.
    fn level(&self, r: f64, slope: (f64, f64)) -> (f64, f64) {
        let pb = r / (slope.1 * slope.1);
        let (a00, a01, a11) = (self.m0, self.m1, self.m2 + pb);
        let det = a00 * a11 - a01 * a01;
        if det.is_nan() || det <= 0.0 {
            return (f64::NAN, f64::INFINITY);
        }
        let (c00, c01) = (a11 / det, -a01 / det);
        let (r0, r1) = (self.my, self.mys + pb * slope.0);
        let a = c00 * r0 + c01 * r1;
        // Var(a) = r (C N C)_00 for the weights' own sums N.
        let u0 = c00 * self.n0 + c01 * self.n1;
        let u1 = c00 * self.n1 + c01 * self.n2;
        // The data's part, plus the slope prior's: its error e_b enters `a` as c01 pb e_b,
        // with Var(e_b) = r / pb.
        let var = r * (u0 * c00 + u1 * c01) + r * c01 * c01 * pb;
        (a, var.max(0.0))
    }
}

/// The voltage level.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct VoltageLevel {
    sums: Sums,
    /// V and V², the last estimate; `None`: not started.
    state: Option<(f64, f64)>,
    low_run: u32,
    high_run: u32,
}

impl VoltageLevel {
    /// Forget everything (the next measurement starts the fit).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// V, the estimate and its standard deviation.
    pub fn estimate(&self) -> Option<(f64, f64)> {
        self.state.map(|(v, p)| (v, p.sqrt()))
    }

    fn restart(&mut self, z: f64, r: f64) {
        *self = Self::default();
        self.sums.add(z);
        self.state = Some((z, r));
    }

    /// One measurement `z` of variance `r`, `dt` s after the previous one; `slope` is the
    /// prior `(mean, sd)` of `dV/dt` (V/s), `window` s the discount time, `gate` the outlier
    /// threshold in standard deviations.
    pub fn step(
        &mut self,
        dt: f64,
        z: f64,
        r: f64,
        slope: (f64, f64),
        window: f64,
        gate: f64,
    ) -> Correction {
        if self.state.is_none() {
            self.restart(z, r);
            return Correction::Accepted;
        }
        self.sums.advance(dt, (-dt / window).exp());
        let (a, var) = self.sums.level(r, slope);
        let limit = gate * (r + var).sqrt();
        let nu = z - a;
        let outcome = if nu > limit {
            self.high_run += 1;
            self.low_run = 0;
            if self.high_run < HIGH_RUN {
                self.state = Some((a, var));
                return Correction::HighRefused;
            }
            Correction::Restarted
        } else if nu < -limit {
            self.low_run += 1;
            self.high_run = 0;
            if self.low_run < LOW_RUN {
                Correction::LowOutlier
            } else {
                Correction::Restarted
            }
        } else {
            self.low_run = 0;
            self.high_run = 0;
            Correction::Accepted
        };
        if outcome == Correction::Restarted {
            self.restart(z, r);
            return outcome;
        }
        self.sums.add(z);
        self.state = Some(self.sums.level(r, slope));
        outcome
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SLOPE: (f64, f64) = (-1.4e-3, 1.4e-3);

    #[test]
    fn a_straight_line_is_tracked_without_lag() {
        let mut f = VoltageLevel::default();
        let mut v = 8.0;
        for _ in 0..1000 {
            f.step(0.1, v, 1e-4, (0.0, 1e-2), 10.0, 5.0);
            v -= 2e-3 * 0.1;
        }
        let (a, sd) = f.estimate().expect("started");
        assert!((a - (v + 2e-4)).abs() < 1e-5, "{a} vs {v}");
        assert!(sd < 3e-3 && sd > 5e-4, "sd {sd}");
    }

    /// Gaussian noise of sd `sd` from a small deterministic generator (Box–Muller on an LCG).
    fn noise(state: &mut u64, sd: f64) -> f64 {
        let mut uniform = || {
            *state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((*state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (u1, u2) = (uniform(), uniform());
        sd * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Runs `trials` fresh filters over `samples` 10 mV-noisy samples of a line of slope
    /// −6e-4 V/s with `slope` as the prior; returns (share of the trials whose last level lay
    /// within 2.58 sd of the truth, mean sd).
    fn coverage(slope: (f64, f64), window: f64, samples: u32, trials: u32) -> (f64, f64) {
        let (r, rate) = (1e-4, -6e-4);
        let mut state = 7;
        let (mut inside, mut sd_sum) = (0u32, 0.0);
        for _ in 0..trials {
            let mut f = VoltageLevel::default();
            let mut v = 7.8;
            for _ in 0..samples {
                v += rate * 0.1;
                f.step(0.1, v + noise(&mut state, 0.01), r, slope, window, 5.0);
            }
            let (a, sd) = f.estimate().expect("started");
            sd_sum += sd;
            if (a - v).abs() <= 2.58 * sd {
                inside += 1;
            }
        }
        (
            f64::from(inside) / f64::from(trials),
            sd_sum / f64::from(trials),
        )
    }

    #[test]
    fn the_level_bound_covers_the_truth_and_narrows_with_what_is_known() {
        let free = (0.0, 1e-2);
        // A long trace: a 30 s window is ~1.7 times narrower than a 10 s one.
        let (c10, sd10) = coverage(free, 10.0, 3000, 400);
        let (c30, sd30) = coverage(free, 30.0, 3000, 400);
        assert!(sd30 < 0.65 * sd10, "sd {sd30} vs {sd10}");
        // 3 s after a start: a slope the model knows narrows the bound...
        let (c_free, sd_free) = coverage(free, 30.0, 30, 2000);
        let (c_known, sd_known) = coverage((-6e-4, 2e-5), 30.0, 30, 2000);
        assert!(sd_known < 0.6 * sd_free, "sd {sd_known} vs {sd_free}");
        // ...and a prior one standard deviation off stays covered, its own error in the bound.
        let (c_off, _) = coverage((-6e-4 - 2e-4, 2e-4), 30.0, 30, 2000);
        for (name, share) in [
            ("10 s", c10),
            ("30 s", c30),
            ("free start", c_free),
            ("known start", c_known),
            ("off start", c_off),
        ] {
            assert!(share > 0.97, "{name}: covered in {share}");
        }
    }

    #[test]
    fn a_spike_above_is_refused_and_a_drop_below_is_believed() {
        let mut f = VoltageLevel::default();
        for _ in 0..100 {
            f.step(0.1, 8.0, 1e-4, SLOPE, 10.0, 5.0);
        }
        let (v, _) = f.estimate().expect("started");
        assert_eq!(
            f.step(0.1, 9.0, 1e-4, SLOPE, 10.0, 5.0),
            Correction::HighRefused
        );
        assert!((f.estimate().expect("started").0 - v).abs() < 1e-3);
        for k in 1..LOW_RUN {
            let c = f.step(0.1, 7.0, 1e-4, SLOPE, 10.0, 5.0);
            assert_eq!(c, Correction::LowOutlier, "{k}");
        }
        let c = f.step(0.1, 7.0, 1e-4, SLOPE, 10.0, 5.0);
        assert_eq!(c, Correction::Restarted);
        assert_eq!(f.estimate().expect("started").0, 7.0);
    }
}
