//! Tests of the missions' nominal velocities.

use super::*;

fn view<'a>(
    positions: &'a [Vec2],
    headings: &'a [Option<f64>],
    charging: &'a [bool],
) -> WorldView<'a> {
    WorldView {
        time: 0.0,
        dt: 0.1,
        positions,
        headings,
        charging,
        obstacles: &[],
    }
}

/// Every grid point against every robot: the definition the fast scan must match.
fn brute_force_centroids(
    arena: &Arena,
    cell: f64,
    positions: &[Vec2],
    excluded: &[bool],
) -> Vec<Vec2> {
    let n = positions.len();
    let mut sum = vec![Vec2::zeros(); n];
    let mut count = vec![0u32; n];
    let nx = (arena.width() / cell).ceil().max(1.0) as usize;
    let ny = (arena.height() / cell).ceil().max(1.0) as usize;
    let (hx, hy) = (arena.width() / nx as f64, arena.height() / ny as f64);
    for iy in 0..ny {
        let qy = arena.min[1] + (iy as f64 + 0.5) * hy;
        for ix in 0..nx {
            let qx = arena.min[0] + (ix as f64 + 0.5) * hx;
            let best = (0..n)
                .filter(|k| !excluded[*k])
                .map(|k| {
                    (
                        k,
                        (positions[k].x - qx).powi(2) + (positions[k].y - qy).powi(2),
                    )
                })
                .fold(None, |b: Option<(usize, f64)>, (k, d)| match b {
                    Some((_, bd)) if bd <= d => b,
                    _ => Some((k, d)),
                });
            if let Some((k, _)) = best {
                sum[k] += Vec2::new(qx, qy);
                count[k] += 1;
            }
        }
    }
    (0..n)
        .map(|k| match count[k] {
            0 => positions[k],
            c => sum[k] / f64::from(c),
        })
        .collect()
}

#[test]
fn the_row_scan_matches_every_point_against_every_robot() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let arena = Arena::default();
    for case in 0..3000 {
        let n = 1 + case % 12;
        let mut positions: Vec<Vec2> = (0..n)
            .map(|_| {
                Vec2::new(
                    rng.gen_range(arena.min[0]..arena.max[0]),
                    rng.gen_range(arena.min[1]..arena.max[1]),
                )
            })
            .collect();
        if case % 7 == 0 && n > 1 {
            // Shared coordinates: parallel lines and exact ties.
            positions[1].x = positions[0].x;
        }
        if case % 11 == 0 && n > 2 {
            positions[2] = positions[0];
        }
        let excluded: Vec<bool> = (0..n).map(|_| rng.gen_bool(0.2)).collect();
        let cell = [0.05, 0.2, 0.37][case % 3];
        let fast = voronoi_centroids(&arena, cell, &positions, &excluded);
        let slow = brute_force_centroids(&arena, cell, &positions, &excluded);
        for (a, b) in fast.iter().zip(&slow) {
            // Equal assignments; the run sums round differently from point-by-point sums.
            assert!((a - b).norm() < 1e-12, "case {case}: {a:?} vs {b:?}");
        }
    }
}

#[test]
fn a_single_robot_cell_is_the_arena_and_its_centroid_the_centre() {
    let c = voronoi_centroids(&Arena::default(), 0.2, &[Vec2::new(1.0, 2.0)], &[false]);
    assert!(c[0].norm() < 1e-9, "{:?}", c[0]);
}

#[test]
fn two_robots_split_the_arena_in_halves() {
    let c = voronoi_centroids(
        &Arena::default(),
        0.2,
        &[Vec2::new(-1.0, 0.0), Vec2::new(1.0, 0.0)],
        &[false, false],
    );
    assert!((c[0] - Vec2::new(-1.5, 0.0)).norm() < 1e-9, "{:?}", c[0]);
    assert!((c[1] - Vec2::new(1.5, 0.0)).norm() < 1e-9, "{:?}", c[1]);
}

#[test]
fn the_first_qp_keeps_the_robot_out_of_the_station() {
    let cfg = MissionConfig {
        kind: MissionKind::Waypoint {
            gain: 1.0,
            tolerance: 0.1,
            waypoints: vec![[0.0, 0.0]],
        },
        ..MissionConfig::default()
    };
    let mut m = Mission::new(cfg, 1, Arena::default(), Vec2::zeros(), 0.3, 0.3, 1).expect("valid");
    // On the keep-out circle, heading straight in: the radial component must vanish.
    let x = [Vec2::new(0.45, 0.0)];
    let u = m.nominal(0, &view(&x, &[None], &[false])).expect("ok");
    assert!(u.x >= -1e-6, "{u:?}");
    // Well outside, the raw command passes (scaled to the speed limit).
    let x = [Vec2::new(2.0, 0.0)];
    let u = m.nominal(0, &view(&x, &[None], &[false])).expect("ok");
    assert!((u - Vec2::new(-0.3, 0.0)).norm() < 1e-9, "{u:?}");
}

#[test]
fn inside_the_station_the_first_qp_pushes_the_robot_out() {
    let mut m = Mission::new(
        MissionConfig::default(),
        1,
        Arena::default(),
        Vec2::zeros(),
        0.3,
        0.3,
        1,
    )
    .expect("valid");
    let x = [Vec2::new(0.0, 0.25)];
    let u = m.nominal(0, &view(&x, &[None], &[false])).expect("ok");
    // h_cs = −0.2: the outward speed must be at least p_cs·0.2.
    assert!(u.y >= 0.2 - 1e-6, "{u:?}");
}

#[test]
fn random_walk_escapes_a_wall() {
    let cfg = MissionConfig {
        kind: MissionKind::RandomWalk(RandomWalk::default()),
        ..MissionConfig::default()
    };
    let mut m = Mission::new(cfg, 1, Arena::default(), Vec2::zeros(), 0.3, 0.3, 3).expect("valid");
    // Facing the east wall from 0.1 m away: the command must turn away (negative u_x
    // component once the heading has turned, and a lateral component now).
    let x = [Vec2::new(2.9, 0.5)];
    let mut heading = 0.0;
    for _ in 0..100 {
        let h = [Some(heading)];
        let u = m.nominal(0, &view(&x, &h, &[false])).expect("ok");
        let (s, c) = f64::sin_cos(heading);
        let omega = (-s * u.x + c * u.y) / 0.05;
        heading = wrap_angle(heading + omega * 0.1);
    }
    assert!(heading.cos() < 0.0, "still facing the wall: {heading}");
}

#[test]
fn collision_rows_keep_robots_apart() {
    let cfg = MissionConfig {
        kind: MissionKind::Waypoint {
            gain: 1.0,
            tolerance: 0.01,
            waypoints: vec![[2.0, 2.0]],
        },
        collision: CollisionAvoidance {
            enabled: true,
            ..CollisionAvoidance::default()
        },
        ..MissionConfig::default()
    };
    let mut m = Mission::new(cfg, 2, Arena::default(), Vec2::zeros(), 0.3, 0.3, 1).expect("valid");
    // Robot 0 heads for (2, 2) with robot 1 sitting 0.3 m in its way.
    let x = [Vec2::new(1.7, 1.7), Vec2::new(1.9121, 1.9121)];
    let u = m
        .nominal(0, &view(&x, &[None, None], &[false, false]))
        .expect("ok");
    let towards = (x[1] - x[0]).normalize();
    assert!(u.dot(&towards) <= 1e-6, "{u:?}");
}

#[test]
fn configs_reject_unknown_fields() {
    let bad = r#"{"kind": {"type": "coverage", "gian": 1.0}}"#;
    assert!(serde_json::from_str::<MissionConfig>(bad).is_err());
    let good = r#"{"kind": {"type": "random_walk", "base_speed": 0.1}}"#;
    let cfg: MissionConfig = serde_json::from_str(good).expect("valid");
    assert!(
        matches!(cfg.kind, MissionKind::RandomWalk(w) if w.base_speed == 0.1 && w.sensors == 8)
    );
}
