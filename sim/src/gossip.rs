//! The simulated gossip of arrival estimates: every robot publishes its `T_a` and phase; each
//! peer receives it after a configurable delay, or not at all with a configurable drop rate.
//! Receivers age what they hold to "now" (`T_a(now) = T_a,reported − (now − t_reported)`) and forget estimates older than
//! `max_age`.

use super::scenario::ScenarioError;
use homeward_common::check::{non_negative, positive};
use homeward_common::wire::Phase;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// How estimates travel between robots. The default is perfect: no delay, no loss.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GossipConfig {
    /// s, latency of every message. Default 0.
    pub delay: f64,
    /// Probability that one message to one peer is lost, in [0, 1). Default 0.
    pub drop_rate: f64,
    /// s, publishing period (0: every control step). Default 0.
    pub period: f64,
    /// s, an estimate older than this leaves the receiver's view. Default 10.
    pub max_age: f64,
}

impl Default for GossipConfig {
    fn default() -> Self {
        Self {
            delay: 0.0,
            drop_rate: 0.0,
            period: 0.0,
            max_age: 10.0,
        }
    }
}

impl GossipConfig {
    pub fn validate(&self) -> Result<(), ScenarioError> {
        for (name, value) in [("gossip.delay", self.delay), ("gossip.period", self.period)] {
            non_negative(name, value)?;
        }
        positive("gossip.max_age", self.max_age)?;
        if !(self.drop_rate.is_finite() && (0.0..1.0).contains(&self.drop_rate)) {
            return Err(ScenarioError::DropRate(self.drop_rate));
        }
        Ok(())
    }
}

/// One published estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// s, when it was sent.
    pub sent: f64,
    /// s, `T_a` at `sent`.
    pub t_a: f64,
    pub phase: Phase,
}

impl Estimate {
    /// `T_a(now) = T_a,reported − (now − t_reported)`.
    pub fn aged(&self, now: f64) -> f64 {
        self.t_a - (now - self.sent)
    }
}

/// The network of `n` robots.
#[derive(Debug, Clone)]
pub struct Gossip {
    cfg: GossipConfig,
    n: usize,
    /// Per (receiver, sender): messages in flight with their delivery time.
    in_flight: Vec<VecDeque<(f64, Estimate)>>,
    /// Per (receiver, sender): the latest delivered estimate.
    latest: Vec<Option<Estimate>>,
    /// Per (receiver, sender): when the sender arrived at the station, as the receiver saw it
    /// (the `sent` of the first charging estimate after one that was not; never earlier than
    /// the true arrival, so a separation kept from it is kept from the arrival).
    arrived: Vec<Option<f64>>,
    last_publish: Vec<f64>,
    rng: ChaCha8Rng,
}

impl Gossip {
    /// `rng` draws the drops only (so a lossless network consumes no randomness).
    pub fn new(cfg: GossipConfig, n: usize, rng: ChaCha8Rng) -> Self {
        Self {
            cfg,
            n,
            in_flight: vec![VecDeque::new(); n * n],
            latest: vec![None; n * n],
            arrived: vec![None; n * n],
            last_publish: vec![f64::NEG_INFINITY; n],
            rng,
        }
    }

    /// Robot `sender` publishes `estimate` (taken at `estimate.sent`), if its period is due.
    pub fn publish(&mut self, sender: usize, estimate: Estimate) {
        let now = estimate.sent;
        if now - self.last_publish[sender] < self.cfg.period - 1e-9 {
            return;
        }
        self.last_publish[sender] = now;
        for receiver in (0..self.n).filter(|r| *r != sender) {
            if self.cfg.drop_rate > 0.0 && self.rng.gen::<f64>() < self.cfg.drop_rate {
                continue;
            }
            let k = receiver * self.n + sender;
            if self.cfg.delay <= 0.0 {
                receive(&mut self.latest[k], &mut self.arrived[k], estimate);
            } else {
                self.in_flight[k].push_back((now + self.cfg.delay, estimate));
            }
        }
    }

    /// Deliver every message due by `now`.
    pub fn deliver(&mut self, now: f64) {
        if self.cfg.delay <= 0.0 {
            return;
        }
        let slots = self.latest.iter_mut().zip(self.arrived.iter_mut());
        for (queue, (latest, arrived)) in self.in_flight.iter_mut().zip(slots) {
            while let Some((at, est)) = queue.front().copied() {
                if at > now + 1e-9 {
                    break;
                }
                queue.pop_front();
                receive(latest, arrived, est);
            }
        }
    }

    /// What `receiver` knows at `now`: `(sender, aged T_a, phase)` for every fresh estimate;
    /// for a charging sender `T_a` is its arrival, `arrived − now` (≤ 0), as the agent's
    /// [`PeerView`](homeward_common::agent::PeerView) takes it.
    pub fn view(
        &self,
        receiver: usize,
        now: f64,
    ) -> impl Iterator<Item = (usize, f64, Phase)> + '_ {
        (0..self.n)
            .filter(move |s| *s != receiver)
            .filter_map(move |s| {
                self.latest[receiver * self.n + s]
                    .filter(|e| now - e.sent <= self.cfg.max_age)
                    .map(|e| {
                        let k = receiver * self.n + s;
                        match (e.phase, self.arrived[k]) {
                            (Phase::Charging, Some(at)) => (s, at - now, e.phase),
                            _ => (s, e.aged(now), e.phase),
                        }
                    })
            })
    }
}

/// A delivered estimate replaces the last; a charging one after one that was not marks the
/// arrival.
fn receive(latest: &mut Option<Estimate>, arrived: &mut Option<f64>, est: Estimate) {
    let was_charging = latest.is_some_and(|l| l.phase == Phase::Charging);
    if est.phase != Phase::Charging {
        *arrived = None;
    } else if !was_charging {
        *arrived = Some(est.sent);
    }
    *latest = Some(est);
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn est(sent: f64, t_a: f64) -> Estimate {
        Estimate {
            sent,
            t_a,
            phase: Phase::Mission,
        }
    }

    #[test]
    fn perfect_gossip_is_immediate_and_aged() {
        let mut g = Gossip::new(GossipConfig::default(), 2, ChaCha8Rng::seed_from_u64(1));
        g.publish(0, est(1.0, 100.0));
        let v: Vec<_> = g.view(1, 3.0).collect();
        assert_eq!(v, vec![(0, 98.0, Phase::Mission)]);
        assert_eq!(g.view(0, 3.0).count(), 0);
        // Too old: forgotten.
        assert_eq!(g.view(1, 20.0).count(), 0);
    }

    #[test]
    fn delayed_messages_arrive_late() {
        let cfg = GossipConfig {
            delay: 0.5,
            ..GossipConfig::default()
        };
        let mut g = Gossip::new(cfg, 2, ChaCha8Rng::seed_from_u64(1));
        g.publish(0, est(1.0, 100.0));
        g.deliver(1.4);
        assert_eq!(g.view(1, 1.4).count(), 0);
        g.deliver(1.5);
        assert_eq!(
            g.view(1, 1.5).collect::<Vec<_>>(),
            vec![(0, 99.5, Phase::Mission)]
        );
    }

    #[test]
    fn a_charging_sender_is_seen_as_arrived_at_its_first_charging_estimate() {
        let cfg = GossipConfig {
            delay: 0.5,
            ..GossipConfig::default()
        };
        let mut g = Gossip::new(cfg, 2, ChaCha8Rng::seed_from_u64(1));
        let charging = |sent: f64| Estimate {
            sent,
            t_a: 900.0,
            phase: Phase::Charging,
        };
        g.publish(0, est(9.0, 1.0));
        g.publish(0, charging(10.0));
        g.publish(0, charging(11.0));
        g.deliver(11.5);
        // Arrived at 10 s (as sent), seen at 12 s.
        assert_eq!(
            g.view(1, 12.0).collect::<Vec<_>>(),
            vec![(0, -2.0, Phase::Charging)]
        );
        // Out again: its own T_a.
        g.publish(0, est(12.0, 1100.0));
        g.deliver(12.5);
        assert_eq!(
            g.view(1, 12.5).collect::<Vec<_>>(),
            vec![(0, 1099.5, Phase::Mission)]
        );
    }

    #[test]
    fn drops_follow_the_rate() {
        let cfg = GossipConfig {
            drop_rate: 0.5,
            max_age: 1e9,
            ..GossipConfig::default()
        };
        let mut g = Gossip::new(cfg, 2, ChaCha8Rng::seed_from_u64(1));
        let mut received = 0;
        for k in 0..1000 {
            let t = f64::from(k);
            g.publish(0, est(t, 1000.0));
            if g.view(1, t).any(|(_, t_a, _)| t_a == 1000.0) {
                received += 1;
            }
        }
        assert!((400..600).contains(&received), "{received}");
    }
}
