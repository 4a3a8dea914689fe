//! The double-sigmoid path `p(s)` (6.6)–(6.8) over arc-length knots, and its tangent (6.23).
//!
//! `s ∈ [0, 1]` is the share of arc length from `w_1`; knots `s_i = L_i / L`. Each segment `i`
//! contributes its linear interpolation `w̄_i(s)` (6.7) weighted by the double sigmoid
//! `σ_i = σ_i^r σ_i^f` (6.8); the first and last segments are stretched by `ε` past the ends.
//!
//! Two choices beyond the thesis:
//! * The sharpness is given per metre, `β = b L`, so that the corner transitions keep the same
//!   width in metres whatever the path's length (the thesis fixes `β` on `s`).
//! * The sigmoid sum leaves `p(0)` and `p(1)` off the end waypoints by `O(e^{−βε})`; a linear
//!   correction `(1 − s) c_0 + s c_1` removes it, so the endpoints are exact.

use super::{logistic, PathError};
use crate::Vec2;
use serde::{Deserialize, Serialize};

/// How closely the smooth path hugs the polyline.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Smoothing {
    /// 1/m, `b` in `β = b L`: the corner transitions are a few `1/b` metres long.
    pub sharpness: f64,
    /// `βε`, the end stretch `ε` of (6.8) in units of `1/β`.
    pub end_stretch: f64,
}

impl Default for Smoothing {
    fn default() -> Self {
        Self {
            sharpness: 10.0,
            end_stretch: 20.0,
        }
    }
}

impl Smoothing {
    pub fn validate(&self) -> Result<(), PathError> {
        for (name, value) in [
            ("smoothing.sharpness", self.sharpness),
            ("smoothing.end_stretch", self.end_stretch),
        ] {
            crate::check::positive(name, value)?;
        }
        Ok(())
    }
}

/// Sigmoid weights below `e^{−CUTOFF}` are skipped: they cannot change an f64 sum.
const CUTOFF: f64 = 40.0;

/// Consecutive waypoints closer than this (m) are merged.
const MERGE: f64 = 1e-9;

/// A smoothed path: the polyline, its knots and the sigmoid parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothPath {
    waypoints: Vec<Vec2>,
    knots: Vec<f64>,
    units: Vec<Vec2>,
    length: f64,
    beta: f64,
    eps: f64,
    smoothing: Smoothing,
    fix: [Vec2; 2],
}

impl SmoothPath {
    /// Smooth `waypoints` (robot first, station last). Coincident consecutive waypoints are
    /// merged; the end waypoints are kept exactly.
    pub fn new(waypoints: &[Vec2], smoothing: Smoothing) -> Result<Self, PathError> {
        let mut path = Self {
            waypoints: Vec::with_capacity(waypoints.len()),
            knots: Vec::with_capacity(waypoints.len()),
            units: Vec::with_capacity(waypoints.len()),
            length: 0.0,
            beta: 0.0,
            eps: 0.0,
            smoothing,
            fix: [Vec2::zeros(); 2],
        };
        path.rebuild(waypoints)?;
        Ok(path)
    }

    /// Replace the waypoints, reusing the buffers. On error `self` is unchanged.
    pub fn rebuild(&mut self, waypoints: &[Vec2]) -> Result<(), PathError> {
        self.smoothing.validate()?;
        if waypoints.len() < 2 {
            return Err(PathError::TooFewWaypoints {
                count: waypoints.len(),
            });
        }
        if let Some(index) = waypoints
            .iter()
            .position(|w| !(w.x.is_finite() && w.y.is_finite()))
        {
            return Err(PathError::NotFinite { index });
        }
        let total: f64 = waypoints.windows(2).map(|p| (p[1] - p[0]).norm()).sum();
        if total <= MERGE {
            return Err(PathError::ZeroLength);
        }
        self.waypoints.clear();
        let last = waypoints[waypoints.len() - 1];
        for w in &waypoints[..waypoints.len() - 1] {
            if self.waypoints.last().is_none_or(|p| (w - p).norm() > MERGE) {
                self.waypoints.push(*w);
            }
        }
        // The last waypoint is the station: keep it, dropping an interior one that coincides.
        if self.waypoints.len() > 1
            && (last - self.waypoints[self.waypoints.len() - 1]).norm() <= MERGE
        {
            self.waypoints.pop();
        }
        self.waypoints.push(last);

        self.units.clear();
        self.knots.clear();
        let mut acc = 0.0;
        self.knots.push(0.0);
        for p in self.waypoints.windows(2) {
            let d = p[1] - p[0];
            let l = d.norm();
            acc += l;
            self.units.push(d / l);
            self.knots.push(acc);
        }
        self.length = acc;
        for k in &mut self.knots {
            *k /= acc;
        }
        let n = self.knots.len();
        self.knots[n - 1] = 1.0;
        self.beta = self.smoothing.sharpness * self.length;
        self.eps = self.smoothing.end_stretch / self.beta;
        self.fix = [Vec2::zeros(); 2];
        let p0 = self.point(0.0);
        let p1 = self.point(1.0);
        self.fix = [self.waypoints[0] - p0, last - p1];
        Ok(())
    }

    /// The waypoints after merging, robot first, station last.
    pub fn waypoints(&self) -> &[Vec2] {
        &self.waypoints
    }

    /// The knots `s_i = L_i / L`, one per waypoint.
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    /// `L`, m.
    pub fn length(&self) -> f64 {
        self.length
    }

    /// `β` of (6.8).
    pub fn beta(&self) -> f64 {
        self.beta
    }

    pub fn smoothing(&self) -> Smoothing {
        self.smoothing
    }

    /// `L (1 − s)`, m: the length left from `p(s)` to the station.
    pub fn remaining(&self, s: f64) -> f64 {
        self.length * (1.0 - s)
    }

    /// `σ_i(s)` of (6.8) for segment `i` (0-based), or `None` when it is negligible.
    fn weight(&self, i: usize, s: f64) -> Option<f64> {
        let segments = self.units.len();
        let lo = self.knots[i] - if i == 0 { self.eps } else { 0.0 };
        let hi = self.knots[i + 1] + if i + 1 == segments { self.eps } else { 0.0 };
        let rise = self.beta * (s - lo);
        let fall = -self.beta * (s - hi);
        (rise > -CUTOFF && fall > -CUTOFF).then(|| logistic(rise) * logistic(fall))
    }

    /// `w̄_i(s)` of (6.7).
    fn interpolate(&self, i: usize, s: f64) -> Vec2 {
        let (a, b) = (self.knots[i], self.knots[i + 1]);
        let t = (s - a) / (b - a);
        self.waypoints[i] * (1.0 - t) + self.waypoints[i + 1] * t
    }

    /// The first segment whose weight at `s` may be non-negligible.
    fn first_segment(&self, s: f64) -> usize {
        let reach = CUTOFF / self.beta;
        // knots[i + 1] ≥ s − reach is needed for segment i to contribute.
        self.knots[1..]
            .partition_point(|k| *k < s - reach)
            .min(self.units.len() - 1)
    }

    /// The segments whose weight `σ_i(s)` is not negligible, with that weight.
    fn weighted_segments(&self, s: f64) -> impl Iterator<Item = (usize, f64)> + '_ {
        let reach = CUTOFF / self.beta;
        (self.first_segment(s)..self.units.len())
            .take_while(move |i| self.knots[*i] <= s + reach + self.eps)
            .filter_map(move |i| self.weight(i, s).map(|w| (i, w)))
    }

    /// `p(s)` (6.6), with exact endpoints.
    pub fn point(&self, s: f64) -> Vec2 {
        let p = self
            .weighted_segments(s)
            .fold(Vec2::zeros(), |p, (i, w)| p + w * self.interpolate(i, s));
        p + (1.0 - s) * self.fix[0] + s * self.fix[1]
    }

    /// `∂p/∂s ≈ L Σ σ_i(s) ê_i` (6.23): the tangent the controller uses (Lemma 11 drops the
    /// sigmoid-derivative terms of (6.10) for large `β`). Its norm is at most `L`.
    pub fn tangent(&self, s: f64) -> Vec2 {
        let t = self
            .weighted_segments(s)
            .fold(Vec2::zeros(), |t, (i, w)| t + w * self.units[i]);
        self.length * t + (self.fix[1] - self.fix[0])
    }

    /// The path parameter of the point of the polyline nearest to `x`.
    pub fn project(&self, x: Vec2) -> f64 {
        let mut best = (f64::INFINITY, 0.0);
        for (i, p) in self.waypoints.windows(2).enumerate() {
            let d = p[1] - p[0];
            let t = ((x - p[0]).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
            let dist = (p[0] + t * d - x).norm();
            if dist < best.0 {
                best = (
                    dist,
                    self.knots[i] + t * (self.knots[i + 1] - self.knots[i]),
                );
            }
        }
        best.1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn zigzag() -> Vec<Vec2> {
        vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(4.0, 0.0),
            Vec2::new(4.0, 3.0),
            Vec2::new(8.0, 6.0),
            Vec2::new(2.0, 9.0),
        ]
    }

    /// Distance from `x` to the polyline.
    fn to_polyline(w: &[Vec2], x: Vec2) -> f64 {
        w.windows(2)
            .map(|p| {
                let d = p[1] - p[0];
                let t = ((x - p[0]).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
                (p[0] + t * d - x).norm()
            })
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn knots_are_arc_length_shares() {
        let p = SmoothPath::new(&zigzag(), Smoothing::default()).expect("valid test input");
        assert!((p.length() - (4.0 + 3.0 + 5.0 + 45f64.sqrt())).abs() < 1e-12);
        let k = p.knots();
        assert_eq!(k[0], 0.0);
        assert_eq!(k[4], 1.0);
        assert!((k[1] - 4.0 / p.length()).abs() < 1e-15);
        assert!((k[3] - 12.0 / p.length()).abs() < 1e-15);
    }

    #[test]
    fn endpoints_are_exact() {
        for sharpness in [0.5, 2.0, 10.0, 1000.0] {
            let smoothing = Smoothing {
                sharpness,
                ..Smoothing::default()
            };
            let w = zigzag();
            let p = SmoothPath::new(&w, smoothing).expect("valid test input");
            assert_eq!(p.point(0.0), w[0], "b = {sharpness}");
            assert!((p.point(1.0) - w[4]).norm() < 1e-15, "b = {sharpness}");
        }
    }

    #[test]
    fn large_beta_hugs_the_polyline() {
        let w = zigzag();
        for (sharpness, tol) in [(10.0, 0.1), (100.0, 0.01), (1e4, 1e-4)] {
            let p = SmoothPath::new(
                &w,
                Smoothing {
                    sharpness,
                    ..Smoothing::default()
                },
            )
            .expect("valid test input");
            let worst = (0..=4000)
                .map(|k| to_polyline(&w, p.point(k as f64 / 4000.0)))
                .fold(0.0, f64::max);
            assert!(worst < tol, "b = {sharpness}: {worst} m off");
            // Away from corners the point sits at its arc length on the polyline.
            let mid = p.point(2.0 / p.length());
            assert!((mid - Vec2::new(2.0, 0.0)).norm() < tol);
            // And the weights do not overflow however far from a knot.
            assert!(p.point(0.5).iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn tangent_has_length_l_on_segments_and_at_most_l_at_corners() {
        let p = SmoothPath::new(&zigzag(), Smoothing::default()).expect("valid test input");
        let l = p.length();
        let on_first = p.tangent(2.0 / l);
        assert!((on_first - Vec2::new(l, 0.0)).norm() < 1e-6 * l);
        for k in 0..=1000 {
            let n = p.tangent(k as f64 / 1000.0).norm();
            assert!(n <= l * (1.0 + 1e-9), "{n} > {l}");
        }
        // The tangent matches the numerical derivative of p away from the corners, where
        // Lemma 11's neglected terms vanish.
        let p = SmoothPath::new(
            &zigzag(),
            Smoothing {
                sharpness: 40.0,
                ..Smoothing::default()
            },
        )
        .expect("valid test input");
        let s = 5.5 / l;
        let h = 1e-7;
        let fd = (p.point(s + h) - p.point(s - h)) / (2.0 * h);
        assert!((fd - p.tangent(s)).norm() < 1e-5 * l);
    }

    #[test]
    fn duplicates_merge_and_bad_input_is_refused() {
        let mut w = zigzag();
        w.insert(1, w[0]);
        w.push(w[w.len() - 1]);
        let p = SmoothPath::new(&w, Smoothing::default()).expect("valid test input");
        assert_eq!(p.waypoints().len(), 5);
        assert_eq!(
            SmoothPath::new(&w[..1], Smoothing::default()),
            Err(PathError::TooFewWaypoints { count: 1 })
        );
        assert_eq!(
            SmoothPath::new(&[Vec2::new(1.0, 1.0); 3], Smoothing::default()),
            Err(PathError::ZeroLength)
        );
        let nan = [Vec2::new(0.0, 0.0), Vec2::new(f64::NAN, 1.0)];
        assert_eq!(
            SmoothPath::new(&nan, Smoothing::default()),
            Err(PathError::NotFinite { index: 1 })
        );
        let mut p = SmoothPath::new(&zigzag(), Smoothing::default()).expect("valid test input");
        let before = p.clone();
        assert!(p.rebuild(&nan).is_err());
        assert_eq!(p, before);
    }

    #[test]
    fn projection_finds_the_arc_length() {
        let p = SmoothPath::new(&zigzag(), Smoothing::default()).expect("valid test input");
        let s = p.project(Vec2::new(4.2, 1.5));
        assert!((s * p.length() - 5.5).abs() < 1e-12);
    }
}
