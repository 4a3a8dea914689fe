//! Honest, self-consistent peers are never quarantined, whatever reaches the table of them.

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

/// One honest peer and what reaches the table of its stream. Every delivered estimate must
/// be accepted and leave the peer unquarantined.
struct Stream {
    t: PeerTable,
    h: Honest,
    rng: ChaCha8Rng,
    /// s, true time; stamps follow it while the peer's telemetry flows.
    clock: f64,
    /// s, publishing period.
    dt: f64,
    /// Chance that gossip loses an estimate.
    loss: f64,
    /// V, bound of the measurement noise.
    noise: f64,
    /// Gossip loses every charging estimate.
    lose_charging: bool,
    /// Chance per mission tick that telemetry stops for a while (the stamp freezes).
    freeze_chance: f64,
    /// Ticks left of a telemetry loss, and the time it has held back.
    frozen: u32,
    lag: f64,
    last_delivered: f64,
}

impl Stream {
    fn new(h: Honest, seed: u64) -> Self {
        Self {
            t: patient_table(),
            h,
            rng: ChaCha8Rng::seed_from_u64(seed),
            clock: 0.0,
            dt: 1.0,
            loss: 0.0,
            noise: 0.0,
            lose_charging: false,
            freeze_chance: 0.0,
            frozen: 0,
            lag: 0.0,
            last_delivered: 0.0,
        }
    }

    fn tick(&mut self, phase: Phase) {
        self.clock += self.dt;
        // A telemetry loss does not outlast the phase it started in.
        if self.frozen > 0 && phase == self.h.e.phase {
            self.frozen -= 1;
            self.lag += self.dt;
            self.h.e.seq += 1;
            let e = self.h.e.clone();
            self.deliver(e);
            return;
        }
        self.frozen = 0;
        if phase == Phase::Mission && self.rng.gen_bool(self.freeze_chance) {
            self.frozen = self.rng.gen_range(1..=20);
        }
        let noise = self.noise * self.rng.gen_range(-1.0..=1.0);
        let e = self.h.step_noisy(self.dt + self.lag, phase, noise);
        self.lag = 0.0;
        self.deliver(e);
    }

    fn deliver(&mut self, e: Estimate) {
        if e.phase == Phase::Charging && self.lose_charging {
            return;
        }
        // Longer gossip gaps make a peer stale; they are not what this tests.
        let forced = self.clock - self.last_delivered > 10.0;
        if !forced && self.loss > 0.0 && self.rng.gen_bool(self.loss) {
            return;
        }
        self.last_delivered = self.clock;
        let now = self.clock + self.rng.gen_range(0.0..0.3);
        let robot = e.robot.clone();
        let (seq, stamp) = (e.seq, e.stamp);
        assert!(self.t.offer(e, now).is_ok(), "seq {seq} refused");
        assert_eq!(self.t.quarantine(&robot, now), None, "stamp {stamp}");
    }

    fn run(&mut self, phase: Phase, duration: f64) {
        let end = self.clock + duration;
        while self.clock < end {
            self.tick(phase);
        }
    }

    /// Charges to full, then stays `dwell` s at the station.
    fn charge(&mut self, dwell: f64) {
        while self.h.v_true < exp(&self.h.e).v0 {
            self.tick(Phase::Charging);
        }
        self.run(Phase::Charging, dwell);
    }

    /// `T_a,full` (5.19) of the model, s.
    fn t_full(&self) -> f64 {
        let d = exp(&self.h.e);
        battery(&d).full_discharge_time(d.v_lb)
    }

    fn cycles(&mut self, n: usize, mission: f64, returning: f64, dwell: f64) {
        let t_full = self.t_full();
        for _ in 0..n {
            self.run(Phase::Mission, mission * t_full);
            self.run(Phase::Returning, returning * t_full);
            self.charge(dwell);
        }
    }

    fn assert_no_verdicts(&self) {
        assert_eq!(Suspicion::ALL.map(|s| self.t.suspicion_count(s)), [0; 6]);
        assert!(self.t.get(&id("a")).is_some_and(|e| e.offences() == 0));
    }
}

fn table_5_2_peer() -> Honest {
    Honest::new("a", TABLE_5_2, TABLE_5_2.v0, 7.25)
}

#[test]
fn model_exact_cycles() {
    let mut s = Stream::new(table_5_2_peer(), 1);
    s.cycles(3, 0.6, 0.3, 300.0);
    // A long stay at full charge: constant voltage, but charging.
    s.charge(2000.0);
    s.assert_no_verdicts();
}

#[test]
fn a_battery_ten_percent_slower_than_its_model() {
    let mut h = table_5_2_peer();
    h.true_rate = 0.9;
    let mut s = Stream::new(h, 2);
    s.cycles(3, 0.6, 0.35, 60.0);
    s.assert_no_verdicts();
}

#[test]
fn a_recharge_whose_charging_estimates_were_lost() {
    let mut s = Stream::new(table_5_2_peer(), 3);
    s.lose_charging = true;
    s.cycles(3, 0.5, 0.3, 100.0);
    s.assert_no_verdicts();
    assert!(s.t.get(&id("a")).is_some_and(|e| e.accepted > 1000));
}

#[test]
fn long_returning_stretches_below_t_a_full() {
    let mut s = Stream::new(table_5_2_peer(), 4);
    s.cycles(2, 0.005, 0.99, 10.0);
    let mut h = table_5_2_peer();
    h.true_rate = 0.9;
    let mut s = Stream::new(h, 5);
    s.cycles(2, 0.0, 0.99, 10.0);
    s.assert_no_verdicts();
}

#[test]
fn lost_telemetry_freezes_the_stamp() {
    let mut s = Stream::new(table_5_2_peer(), 6);
    s.run(Phase::Mission, 30.0);
    // A minute without measurements: the peer republishes, its stamp stands still.
    s.frozen = 60;
    s.run(Phase::Mission, 200.0);
    s.run(Phase::Returning, 200.0);
    s.charge(10.0);
    s.assert_no_verdicts();
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Random discharge models, batteries up to 10 % off their model, sub-millivolt noise,
    /// gossip losses, lost charging estimates, telemetry losses: never a verdict.
    #[test]
    fn honest_streams_are_never_quarantined(
        seed in any::<u64>(),
        k_e in 5e-4..5e-3f64,
        k_b in 1.0..1.4f64,
        true_rate in 0.9..1.1f64,
        v_m_margin in 0.0..0.3f64,
        dt in 0.5..5.0f64,
        loss in 0.0..0.6f64,
        lose_charging in any::<bool>(),
        freeze_chance in 0.0..0.02f64,
        cycles in 1..4usize,
    ) {
        let d = Discharge { k_e, k_b, ..TABLE_5_2 };
        let mut h = Honest::new("a", d, d.v0, d.v_lb + v_m_margin);
        h.true_rate = true_rate;
        let mut s = Stream::new(h, seed);
        s.dt = dt;
        s.loss = loss;
        s.noise = 0.0009;
        s.lose_charging = lose_charging;
        s.freeze_chance = freeze_chance;
        // Fractions of T_a,full that keep the true voltage above V_lb.
        let budget = 0.95 / true_rate.max(1.0);
        for _ in 0..cycles {
            let mission = s.rng.gen_range(0.3..0.7) * budget;
            let returning = s.rng.gen_range(0.05..0.25) * budget;
            s.h.charge_rate = s.rng.gen_range(0.005..0.05);
            let dwell = s.rng.gen_range(0.0..120.0);
            s.cycles(1, mission, returning, dwell);
        }
        s.assert_no_verdicts();
    }
}
