//! The estimator against synthetic traces of known batteries.

use super::*;
use crate::battery::TABLE_5_1;
use rand::Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;

const V_LB: f64 = 7.2;

fn table_5_1() -> ExponentialBattery {
    TABLE_5_1.battery()
}

fn on() -> EstimatorSettings {
    EstimatorSettings {
        enabled: true,
        ..EstimatorSettings::default()
    }
}

pub(super) fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A synthetic robot: a true battery, noise and a sag proportional to a load that changes
/// every 20 s.
struct Trace {
    truth: ExponentialBattery,
    noise: f64,
    sag: f64,
    rng: ChaCha8Rng,
}

impl Trace {
    /// Run `sorties` discharges from `V0` down to `v_end` at period `dt`, feeding `e`;
    /// returns the least margin of the true voltage over the estimator's bound and the share
    /// of samples in which the bound was above the truth.
    fn run(&mut self, e: &mut BatteryEstimator, sorties: usize, v_end: f64, dt: f64) -> (f64, f64) {
        let mut least = f64::INFINITY;
        let (mut above, mut samples) = (0u32, 0u32);
        for _ in 0..sorties {
            let mut v = self.truth.v0();
            let mut load = 0.0;
            let mut t = 0.0;
            while v > v_end {
                if (t / 20.0_f64).fract() < dt / 20.0 {
                    load = self.rng.gen_range(0.0..0.4);
                }
                let y = v - self.sag * load + self.noise * gauss(&mut self.rng);
                let r = e.observe(dt, y, load, true);
                let bound = r.voltage - r.reserve.voltage_margin;
                least = least.min(v - bound);
                samples += 1;
                if bound > v {
                    above += 1;
                }
                v = self.truth.discharge(v, dt);
                t += dt;
            }
            e.observe(dt, v, 0.0, false);
        }
        (least, f64::from(above) / f64::from(samples))
    }
}

fn trace(truth: ExponentialBattery, noise: f64, sag: f64, seed: u64) -> Trace {
    Trace {
        truth,
        noise,
        sag,
        rng: ChaCha8Rng::seed_from_u64(seed),
    }
}

#[test]
fn default_settings_are_valid_and_bad_ones_are_named() {
    assert_eq!(EstimatorSettings::default().validate(), Ok(()));
    let bad = EstimatorSettings {
        forgetting: 0.0,
        ..EstimatorSettings::default()
    };
    assert_eq!(
        bad.validate().map_err(|e| e.name),
        Err("estimator.forgetting")
    );
    let bad = EstimatorSettings {
        noise_std: f64::NAN,
        ..EstimatorSettings::default()
    };
    assert_eq!(
        bad.validate().map_err(|e| e.name),
        Err("estimator.noise_std")
    );
    for guard in [-0.01, 0.25] {
        let bad = EstimatorSettings {
            spacing_guard: guard,
            ..EstimatorSettings::default()
        };
        assert_eq!(
            bad.validate().map_err(|e| e.name),
            Err("estimator.spacing_guard")
        );
    }
}

#[test]
fn before_any_data_the_model_is_more_pessimistic_than_the_configured_one() {
    let e = BatteryEstimator::new(on(), table_5_1(), V_LB).expect("valid");
    let c = e.reserve();
    assert!(c.full_discharge_time(V_LB) < table_5_1().full_discharge_time(V_LB));
    assert_eq!(c.v0(), 8.1);
}

#[test]
fn recovers_known_parameters_from_a_noisy_sagging_trace() {
    // k_e 8 % below and k_b 7 % above the configuration, 10 mV of noise, 0.05 V per m/s sag.
    let truth = ExponentialBattery::new(TABLE_5_1.v0, TABLE_5_1.k_b * 1.07, TABLE_5_1.k_e * 0.92)
        .expect("valid");
    let mut t = trace(truth, 0.01, 0.05, 7);
    let mut e = BatteryEstimator::new(on(), table_5_1(), V_LB).expect("valid");
    let (least, above) = t.run(&mut e, 3, 7.25, 0.1);
    let r = e.report();
    let rel = |a: f64, b: f64| (a - b).abs() / b;
    assert!(
        rel(r.k_e, truth.k_e()) < 0.02,
        "k_e {} vs {}",
        r.k_e,
        truth.k_e()
    );
    assert!(
        rel(r.k_b, truth.k_b()) < 0.03,
        "k_b {} vs {}",
        r.k_b,
        truth.k_b()
    );
    assert!((r.sag - 0.05).abs() < 0.01, "sag {}", r.sag);
    assert!((r.noise_std - 0.01).abs() < 0.002, "noise {}", r.noise_std);
    assert!(r.k_e_interval[0] <= truth.k_e() && truth.k_e() <= r.k_e_interval[1]);
    assert!(!r.at_edge);
    // The conservative model reaches V_lb no later than the truth, by little.
    let (tc, tt) = (
        e.reserve().full_discharge_time(V_LB),
        truth.full_discharge_time(V_LB),
    );
    assert!(
        tc <= tt && tc > 0.97 * tt,
        "conservative {tc} s, truth {tt} s"
    );
    // The bound the agent steps with is a one-sided 99.5 % bound: above the true voltage in
    // few samples, and then by less than the noise.
    assert!(
        above < 0.01,
        "bound above the truth in {:.2} % of samples",
        100.0 * above
    );
    assert!(least > -0.005, "least margin {least}");
    assert_eq!(r.charges, 3);
}

#[test]
fn the_conservative_side_covers_the_truth_at_the_stated_rate() {
    // 200 batteries drawn within ±10 % of the configuration, one charge each at 2 Hz: the
    // conservative model must reach V_lb before the truth does in at least 99 % of them
    // (credible mass 0.99 on k_e and 2.58 σ on the floor); allow the sampling slack of 200
    // draws (a 99 % rate fails more than 6 of 200 with probability below 1 %).
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut misses = 0;
    let mut covered_k_e = 0;
    for seed in 0..200 {
        let truth = ExponentialBattery::new(
            8.1,
            TABLE_5_1.k_b * (1.0 + rng.gen_range(-0.1..0.1)),
            0.0012 * (1.0 + rng.gen_range(-0.1..0.1)),
        )
        .expect("valid");
        let mut t = trace(truth, 0.01, 0.0, seed);
        let mut e = BatteryEstimator::new(on(), table_5_1(), V_LB).expect("valid");
        t.run(&mut e, 1, 7.5, 0.5);
        if e.reserve().full_discharge_time(V_LB) > truth.full_discharge_time(V_LB) {
            misses += 1;
        }
        let [lo, hi] = e.report().k_e_interval;
        if lo <= truth.k_e() && truth.k_e() <= hi {
            covered_k_e += 1;
        }
    }
    assert!(
        misses <= 6,
        "{misses} of 200 conservative models were optimistic"
    );
    assert!(
        covered_k_e >= 190,
        "k_e interval covered the truth {covered_k_e} of 200 times"
    );
}

#[test]
fn an_ageing_battery_is_followed() {
    // k_e grows 1 % per charge; in the 7th charge, the fit sees the aged battery and the
    // conservative model is pessimistic about it again.
    let mut e = BatteryEstimator::new(on(), table_5_1(), V_LB).expect("valid");
    let mut truth = table_5_1();
    for seed in 0..7 {
        truth = TABLE_5_1.with_k_e(truth.k_e() * 1.01).expect("valid");
        let v_end = if seed < 6 { 7.3 } else { 7.6 };
        trace(truth, 0.01, 0.0, seed).run(&mut e, 1, v_end, 0.5);
    }
    let r = e.report();
    assert!(
        (r.k_e - truth.k_e()).abs() / truth.k_e() < 0.03,
        "{} vs {}",
        r.k_e,
        truth.k_e()
    );
    let c = e.reserve();
    let v = 7.6;
    assert!(
        c.arrival_time(v, V_LB) <= truth.arrival_time(v, V_LB),
        "{c:?} vs {truth:?}"
    );
}

#[test]
fn spikes_do_not_move_the_bound_and_bad_samples_are_counted() {
    let mut e = BatteryEstimator::new(on(), table_5_1(), V_LB).expect("valid");
    let b = table_5_1();
    let mut v = 8.1;
    let mut last = 0.0;
    for k in 0..600 {
        let y = if k == 300 { 12.0 } else { v };
        let r = e.observe(0.1, y, 0.0, true);
        last = r.voltage - r.reserve.voltage_margin;
        v = b.discharge(v, 0.1);
    }
    assert!(last < v, "bound {last} above the truth {v}");
    assert!(v - last < 0.02, "bound {last} far below the truth {v}");
    assert_eq!(e.counters.high_refused, 1);
    let r = e.observe(0.1, f64::NAN, 0.0, true);
    assert_eq!(r.voltage - r.reserve.voltage_margin, last);
    assert_eq!(e.counters.invalid, 1);
}

#[test]
fn the_fit_survives_a_restart_and_refuses_another_prior() {
    let truth = TABLE_5_1.with_k_e(0.0012 * 1.06).expect("valid");
    let mut e = BatteryEstimator::new(on(), table_5_1(), V_LB).expect("valid");
    trace(truth, 0.01, 0.0, 3).run(&mut e, 2, 7.3, 0.5);
    let saved = e.save();
    let back = BatteryEstimator::restore(on(), table_5_1(), V_LB, &saved).expect("restores");
    // The restored fit refits once more (its noise level moves by a hair).
    let (a, b) = (back.model().k_e(), e.model().k_e());
    assert!((a - b).abs() < 1e-6 * b, "{a} vs {b}");
    let (a, b) = (back.report().k_e, e.report().k_e);
    assert!((a - b).abs() < 1e-6 * b, "{a} vs {b}");
    let other = EstimatorSettings {
        k_e_range: 0.2,
        ..on()
    };
    assert!(matches!(
        BatteryEstimator::restore(other, table_5_1(), V_LB, &saved),
        Err(RestoreError::PriorChanged)
    ));
    assert!(matches!(
        BatteryEstimator::restore(on(), table_5_1(), V_LB, "{\"version\": 1"),
        Err(RestoreError::Parse(_))
    ));
}
