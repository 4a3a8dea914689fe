//! Coordination barriers: pairwise arrival-time separation `h_cij` (5.23)–(5.25), the `V_m`
//! lower bound `h_L` (5.28)–(5.29), the upper guard `h_U`, and their min-composition with the
//! ε almost-active set (5.32)–(5.33).

use super::Barrier;
use crate::battery::ExponentialBattery;

/// How to orient a pair whose arrival times are (almost) equal (Remark 4): the robot whose
/// id sorts first is treated as the earlier arrival, so both sides push apart consistently.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TieBreak {
    /// This robot's id sorts before the peer's: treat `T_ai − T_aj` as negative.
    SelfFirst,
    /// The peer's id sorts first: treat `T_ai − T_aj` as positive.
    PeerFirst,
}

impl TieBreak {
    pub fn from_ids(own: &str, peer: &str) -> Self {
        if own < peer {
            TieBreak::SelfFirst
        } else {
            TieBreak::PeerFirst
        }
    }

    /// The arrival-time gap `raw` (s), or `∓floor` oriented by the tie when it is smaller
    /// than `floor`: the log of the pairwise barrier is undefined at a tie.
    pub fn gap(self, raw: f64, floor: f64) -> f64 {
        if raw.abs() >= floor {
            raw
        } else {
            match self {
                TieBreak::SelfFirst => -floor,
                TieBreak::PeerFirst => floor,
            }
        }
    }
}

/// `h_cij = ln(|T_ai − T_aj| / δ_t)` (5.23) with the decentralised derivative (5.25)–(5.26),
/// keeping the `k_e` factor that (5.26) drops ((5.25) has it):
/// `ḣ = −(T_ai − T_aj)/|T_ai − T_aj|² · η_i / (k_ei (k_bi + V_mi − V0i))`; the `−1`s of both
/// `Ṫ_a` cancel, so the drift is zero.
///
/// `|T_ai − T_aj|` below `tie_floor` is replaced by `±tie_floor`, oriented by `tie`.
pub fn pair_barrier(
    battery: &ExponentialBattery,
    v_m: f64,
    own_t_a: f64,
    peer_t_a: f64,
    delta_t: f64,
    tie_floor: f64,
    tie: TieBreak,
) -> Barrier {
    let diff = tie.gap(own_t_a - peer_t_a, tie_floor);
    let dta_deta = -1.0 / (battery.k_e() * (battery.k_b() + v_m - battery.v0()));
    Barrier {
        h: (diff.abs() / delta_t).ln(),
        drift: 0.0,
        gain: [0.0, 0.0, diff / (diff * diff) * dta_deta],
    }
}

/// The least common slack `s ≥ 0` that makes every pairwise condition
/// `ḣ_k ≥ −β h_k − s` feasible for one `η ∈ [lo, hi]`, with `ḣ_k = g_k η` (the pair
/// barriers' `η` gains; their drift is zero): `s = max(0, −max_η min_k (g_k η + β h_k))`.
/// The maximiser balances the worst pair on each side, so a robot squeezed between peers
/// shares the deficit with its neighbours instead of freezing; they then feel it and pass it
/// on, until a gap with room absorbs it. `None` without pairs, or with an empty interval.
pub fn shared_slack(pairs: &[Barrier], beta: f64, lo: f64, hi: f64) -> Option<f64> {
    // Written so that a NaN bound refuses too.
    if pairs.is_empty() || lo.partial_cmp(&hi).is_none_or(|o| o.is_gt()) {
        return None;
    }
    let worst = |eta: f64| {
        pairs
            .iter()
            .map(|b| b.gain[2] * eta + beta * b.h)
            .fold(f64::INFINITY, f64::min)
    };
    // No pair short at the η nearest zero: no slack (the common case, without a search).
    if worst(0.0_f64.clamp(lo, hi)) >= 0.0 {
        return Some(0.0);
    }
    // The minimum of lines is concave: a ternary search finds its maximum (flat parts of a
    // concave function lie only at the top).
    let (mut a, mut b) = (lo, hi);
    // (2/3)^60 of the interval: far below what the rows' tolerance can tell apart. The slack
    // is the value at the point found, so those rows are feasible there whatever the rest.
    for _ in 0..60 {
        let m1 = a + (b - a) / 3.0;
        let m2 = b - (b - a) / 3.0;
        if worst(m1) < worst(m2) {
            a = m1;
        } else {
            b = m2;
        }
    }
    let best = worst(0.5 * (a + b)).max(worst(lo)).max(worst(hi));
    best.is_finite().then(|| (-best).max(0.0))
}

/// `h_L = k_p ln(V_m / V_lb)` (5.28); `ḣ_L = k_p η / V_m` (5.29).
pub fn lower_bound_barrier(v_m: f64, v_lb: f64, k_p: f64) -> Barrier {
    Barrier {
        h: k_p * (v_m / v_lb).ln(),
        drift: 0.0,
        gain: [0.0, 0.0, k_p / v_m],
    }
}

/// `h_U = k_p ln(V_m,max / V_m)`; `ḣ_U = −k_p η / V_m` (not in the thesis: an engineering guard below `V0`).
pub fn upper_bound_barrier(v_m: f64, v_m_max: f64, k_p: f64) -> Barrier {
    Barrier {
        h: k_p * (v_m_max / v_m).ln(),
        drift: 0.0,
        gain: [0.0, 0.0, -k_p / v_m],
    }
}

/// The min-composition `h_ci = min_k h_k` (5.32) and its ε almost-active set
/// `I_ε = {k : h_k − h_ci < ε}` (5.33).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Composition {
    /// `h_ci`, the smallest member value.
    pub h: f64,
    /// Index of a member attaining the minimum.
    pub argmin: usize,
}

impl Composition {
    /// Whether member `h_k` belongs to the ε almost-active set.
    pub fn in_active_set(&self, h_k: f64, epsilon: f64) -> bool {
        h_k - self.h < epsilon
    }
}

/// Compose the barriers' values; `None` for an empty list.
pub fn compose(values: impl IntoIterator<Item = f64>) -> Option<Composition> {
    let mut best: Option<Composition> = None;
    for (k, h) in values.into_iter().enumerate() {
        if best.is_none_or(|b| h < b.h) {
            best = Some(Composition { h, argmin: k });
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::battery::TABLE_5_1;

    fn battery() -> ExponentialBattery {
        TABLE_5_1.battery()
    }

    #[test]
    fn pair_gain_matches_the_chain_rule() {
        // Finite difference of h_cij in V_m: dh/dV_m · η equals gain · η.
        let b = battery();
        let (v, v_m, peer) = (7.9, 7.4, 100.0);
        let h = |v_m: f64| ((b.arrival_time(v, v_m) - peer).abs() / 50.0).ln();
        let e = 1e-7;
        let fd = (h(v_m + e) - h(v_m - e)) / (2.0 * e);
        let bar = pair_barrier(
            &b,
            v_m,
            b.arrival_time(v, v_m),
            peer,
            50.0,
            1e-3,
            TieBreak::SelfFirst,
        );
        assert!(
            (bar.gain[2] - fd).abs() < 1e-5 * fd.abs(),
            "{} vs {}",
            bar.gain[2],
            fd
        );
        assert_eq!(bar.drift, 0.0);
        assert!((bar.h - h(v_m)).abs() < 1e-12);
    }

    #[test]
    fn ties_are_broken_in_opposite_directions() {
        let b = battery();
        let own = pair_barrier(
            &b,
            7.4,
            100.0,
            100.0,
            50.0,
            1e-3,
            TieBreak::from_ids("a", "b"),
        );
        let peer = pair_barrier(
            &b,
            7.4,
            100.0,
            100.0,
            50.0,
            1e-3,
            TieBreak::from_ids("b", "a"),
        );
        assert!(own.h.is_finite() && peer.h.is_finite());
        // "a" is treated as earlier: raising its V_m (η > 0) shortens T_a and increases h.
        assert!(own.gain[2] > 0.0);
        assert!(peer.gain[2] < 0.0);
    }

    #[test]
    fn bounds_vanish_at_their_limits() {
        assert_eq!(lower_bound_barrier(7.2, 7.2, 1.0).h, 0.0);
        assert_eq!(upper_bound_barrier(7.9, 7.9, 1.0).h, 0.0);
        assert!(lower_bound_barrier(7.5, 7.2, 1.0).gain[2] > 0.0);
        assert!(upper_bound_barrier(7.5, 7.9, 1.0).gain[2] < 0.0);
    }

    fn pair(h: f64, g: f64) -> Barrier {
        Barrier {
            h,
            drift: 0.0,
            gain: [0.0, 0.0, g],
        }
    }

    #[test]
    fn shared_slack_balances_a_squeeze() {
        let beta = 0.05;
        // Behind and ahead both short by the same amount, equal gains: no η helps one without
        // hurting the other, so the slack is the deficit itself (at η = 0).
        let squeeze = [pair(-0.04, 2.0), pair(-0.04, -2.0)];
        let s = shared_slack(&squeeze, beta, -1.0, 1.0).expect("pairs");
        assert!((s - beta * 0.04).abs() < 1e-9, "{s}");
        // One side short, the other with room: the balance point spends half the room,
        // g η = β (h_a − h_b) / 2, and the slack is the mean deficit.
        let lopsided = [pair(-0.04, 2.0), pair(0.02, -2.0)];
        let s = shared_slack(&lopsided, beta, -1.0, 1.0).expect("pairs");
        assert!((s - beta * 0.01).abs() < 1e-9, "{s}");
        // Room enough: no slack.
        let roomy = [pair(-0.01, 2.0), pair(0.5, -2.0)];
        assert_eq!(shared_slack(&roomy, beta, -1.0, 1.0), Some(0.0));
        // A bound on η can make it larger: pushed against the floor (η ≥ 0).
        let floored = shared_slack(&[pair(-0.04, -2.0)], beta, 0.0, 1.0).expect("pairs");
        assert!((floored - beta * 0.04).abs() < 1e-9, "{floored}");
        assert_eq!(shared_slack(&[], beta, -1.0, 1.0), None);
        assert_eq!(shared_slack(&squeeze, beta, 1.0, -1.0), None);
    }

    #[test]
    fn composition_picks_the_minimum_and_the_epsilon_set() {
        let c = compose([0.5, -0.2, 0.1, -0.15]).expect("non-empty");
        assert_eq!(c.argmin, 1);
        assert_eq!(c.h, -0.2);
        assert!(c.in_active_set(-0.15, 0.1));
        assert!(!c.in_active_set(0.1, 0.1));
        assert!(compose(std::iter::empty()).is_none());
    }
}
