//! The power fit (FW2) against synthetic traces: recovery, coverage, Lemma 12, refusals.

use super::power::*;
use super::tests::gauss;
use crate::power::PowerModel;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The straight-line part of the Scout Mini surface (6.75) with its payload.
fn configured() -> PowerModel {
    crate::power::UnicyclePower::scout_mini_with_payload().linear()
}

fn scaled(m: PowerModel, k: [f64; 3]) -> PowerModel {
    PowerModel {
        m0: m.m0 * k[0],
        m1: m.m1 * k[1],
        m2: m.m2 * k[2],
    }
}

/// `n` samples at 10 Hz of a robot whose speed wanders over [0, 1] m/s, power from `truth`
/// with Gaussian noise of `noise` W.
fn trace(fit: &mut PowerFit, truth: PowerModel, n: usize, noise: f64, rng: &mut ChaCha8Rng) {
    for _ in 0..n {
        let v: f64 = rng.gen_range(0.0..1.0);
        let e = gauss(rng);
        fit.observe(0.1, v, None, truth.power(v) + noise * e)
            .expect("plausible");
    }
}

#[test]
fn known_coefficients_are_recovered() {
    let truth = scaled(configured(), [1.2, 0.8, 1.3]);
    let mut fit = PowerFit::new(configured(), PowerFitSettings::default()).expect("valid");
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    trace(&mut fit, truth, 3000, 3.0, &mut rng);
    let r = fit.report(0.5, 1.0);
    assert!(
        (r.fitted.m0 / truth.m0 - 1.0).abs() < 0.03,
        "{:?}",
        r.fitted
    );
    for v in [0.1, 0.5, 1.0] {
        let e = r.fitted.power(v) / truth.power(v) - 1.0;
        assert!(e.abs() < 0.01, "P({v}) off by {e}");
    }
    assert!((r.noise_w - 3.0).abs() < 0.3, "noise {}", r.noise_w);
    let v_star = (truth.m0 / truth.m2).sqrt();
    assert!(r.v_star_bounds[0] <= v_star && v_star <= r.v_star_bounds[1]);
}

#[test]
fn the_credible_interval_of_v_star_covers_the_truth() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut covered = 0;
    for _ in 0..200 {
        let k = [0, 1, 2].map(|_| rng.gen_range(0.7..1.3));
        let truth = scaled(configured(), k);
        let mut fit = PowerFit::new(configured(), PowerFitSettings::default()).expect("ok");
        trace(&mut fit, truth, 400, 5.0, &mut rng);
        let b = fit.report(0.5, 1.0).v_star_bounds;
        let v_star = (truth.m0 / truth.m2).sqrt();
        covered += usize::from(b[0] <= v_star && v_star <= b[1]);
    }
    // 2.58 σ: 99 % nominal; at least 95 % of 200.
    assert!(covered >= 190, "covered {covered} of 200");
}

#[test]
fn lemma_12_is_judged_on_the_fit() {
    let settings = PowerFitSettings::default();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    // As configured: v* = 0.874 m/s, v_r 0.5, u_max 1.0.
    let mut fit = PowerFit::new(configured(), settings).expect("valid");
    trace(&mut fit, configured(), 100, 3.0, &mut rng);
    assert_eq!(
        fit.report(0.5, 1.0).lemma_12,
        Lemma12::Unsure,
        "too few samples"
    );
    trace(&mut fit, configured(), 2000, 3.0, &mut rng);
    let r = fit.report(0.5, 1.0);
    assert_eq!(r.lemma_12, Lemma12::Holds);
    assert!(!r.underpriced);
    // Drag three times the configuration: v* = 0.50 → 0.87/√3 ≈ 0.50 m/s < v_r = 0.6.
    let heavy = scaled(configured(), [1.0, 1.0, 3.0]);
    let mut fit = PowerFit::new(configured(), settings).expect("valid");
    trace(&mut fit, heavy, 3000, 3.0, &mut rng);
    let r = fit.report(0.6, 1.0);
    assert_eq!(r.lemma_12, Lemma12::Broken, "{r:?}");
    assert!(r.underpriced, "the return costs more than configured");
}

#[test]
fn implausible_and_turning_samples_are_left_out_and_counted() {
    let mut fit = PowerFit::new(configured(), PowerFitSettings::default()).expect("valid");
    assert_eq!(
        fit.observe(0.1, 0.5, None, f64::NAN),
        Err(PowerSkip::Implausible)
    );
    assert_eq!(
        fit.observe(0.1, 0.5, None, -1.0),
        Err(PowerSkip::Implausible)
    );
    assert_eq!(
        fit.observe(0.1, 0.5, Some(0.5), 40.0),
        Err(PowerSkip::Turning)
    );
    assert_eq!(fit.observe(0.1, 0.5, Some(0.05), 40.0), Ok(()));
    let r = fit.report(0.5, 1.0);
    assert_eq!(
        (r.samples, r.skipped_implausible, r.skipped_turning),
        (1, 2, 1)
    );
    let bad = PowerFitSettings {
        memory_s: 0.0,
        ..PowerFitSettings::default()
    };
    let e = PowerFit::new(configured(), bad).expect_err("refused");
    assert_eq!(
        e.to_string(),
        "`power_fit.memory_s` = 0: must be finite and > 0"
    );
}
