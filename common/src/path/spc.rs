//! Turning angles (6.45) and Sequential Path Construction (6.43), Lemma 14.

use crate::Vec2;

/// `ψ_i` (6.45) at every interior waypoint, radians in `[0, π]`; zero-length neighbours give 0.
pub fn turning_angles(waypoints: &[Vec2]) -> Vec<f64> {
    waypoints
        .windows(3)
        .map(|w| {
            let (a, b) = (w[1] - w[0], w[2] - w[1]);
            // atan2 of |a × b| and a · b is (6.45)'s arccos without its loss of precision
            // near 0 and π.
            if a.norm() > 0.0 && b.norm() > 0.0 {
                (a.x * b.y - a.y * b.x).abs().atan2(a.dot(&b))
            } else {
                0.0
            }
        })
        .collect()
}

/// `Σ |ψ_i|`, the total turning of a polyline.
pub fn total_turning(waypoints: &[Vec2]) -> f64 {
    turning_angles(waypoints).iter().map(|a| a.abs()).sum()
}

/// Polyline length `Σ ‖w_{i+1} − w_i‖`.
pub fn polyline_length(waypoints: &[Vec2]) -> f64 {
    waypoints.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// Sequential Path Construction (6.43): `{w_1, κ w_1 + (1 − κ) w_2, w_2, …, w_n}`.
///
/// The thesis writes the new first waypoint as the robot's position `x(kT)`, which equals the
/// old `w_1` because `w_1` tracks the robot while the path is not frozen (Definition 8). Using
/// the tracked `w_1` itself keeps Lemma 14 exact: the inserted point lies on the first
/// segment, so length and total turning are unchanged, and `ψ_2 = 0`.
pub fn sequential_path(current: &[Vec2], kappa: f64) -> Vec<Vec2> {
    let mut out = Vec::with_capacity(current.len() + 1);
    if let [first, second, ..] = current {
        out.push(*first);
        out.push(kappa * first + (1.0 - kappa) * second);
        out.extend_from_slice(&current[1..]);
    } else {
        out.extend_from_slice(current);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn right_angle_and_straight_line() {
        let w = [
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(1.0, 2.0),
        ];
        let a = turning_angles(&w);
        assert!((a[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert_eq!(a[1], 0.0);
    }

    proptest! {
        /// Lemma 14: SPC keeps the length and the total turning of any path.
        #[test]
        fn spc_keeps_length_and_turning(
            pts in proptest::collection::vec((-50.0..50.0f64, -50.0..50.0f64), 2..12),
            kappa in 0.5..0.999f64,
        ) {
            let w: Vec<Vec2> = pts.iter().map(|(x, y)| Vec2::new(*x, *y)).collect();
            let new = sequential_path(&w, kappa);
            prop_assert_eq!(new.len(), w.len() + 1);
            prop_assert_eq!(new[0], w[0]);
            prop_assert_eq!(new[new.len() - 1], w[w.len() - 1]);
            let (l0, l1) = (polyline_length(&w), polyline_length(&new));
            prop_assert!((l0 - l1).abs() <= 1e-12 * (1.0 + l0), "{} vs {}", l0, l1);
            let (t0, t1) = (total_turning(&w), total_turning(&new));
            prop_assert!((t0 - t1).abs() <= 1e-12 * (1.0 + t0), "{} vs {}", t0, t1);
            prop_assert!(turning_angles(&new)[0] < 1e-12);
        }
    }
}
