//! Tests of the mazes, the occupancy grid and the explorer's geometry.

use super::*;

#[test]
fn builtin_mazes_are_closed_connected_and_have_room_for_the_station() {
    for m in Maze::builtin() {
        let g = &m.grid;
        assert_eq!((g.cols, g.rows), (SIDE, SIDE), "{}", m.name);
        for i in 0..SIDE {
            for c in [(i, 0), (i, SIDE - 1), (0, i), (SIDE - 1, i)] {
                assert!(g.is_occupied(c), "{}: outer wall open at {c:?}", m.name);
            }
        }
        let station = g.cell_of(m.station).expect("station on the grid");
        let reached = g.flood(station);
        let unreached = (0..SIDE * SIDE)
            .filter(|&i| !g.is_occupied(g.cell_at(i)) && !reached[i])
            .count();
        assert_eq!(unreached, 0, "{}: free cells cut off", m.name);
        assert!(
            g.clearance(m.station, 2.0) >= STATION_CLEARANCE,
            "{}",
            m.name
        );
        assert!(!g.occupied_at(m.start), "{}", m.name);
        assert!(g.clearance(m.start, 1.0) >= 0.5, "{}", m.name);
        assert!(((m.start - m.station).norm() - 1.0).abs() < 1e-9);
        // Worth exploring: between 40 % and 85 % of the world is free.
        let free = g.free_cells() as f64 / (SIDE * SIDE) as f64;
        assert!(
            (0.4..0.85).contains(&free),
            "{}: free fraction {free}",
            m.name
        );
    }
}

#[test]
fn corridors_are_two_metres_wide() {
    let m = Maze::generate(MazeLayout::Corridors, 1);
    // Away from the walls' posts, every lattice cell interior is free over ≥ 2 m.
    for y in 0..10 {
        for x in 0..10 {
            let centre = Vec2::new(x as f64 * 3.0 + 1.5, y as f64 * 3.0 + 1.5);
            assert!(m.grid.clearance(centre, 1.0) >= 1.0, "lattice cell {x},{y}");
        }
    }
}

#[test]
fn layouts_differ_and_seeds_reproduce() {
    let all = Maze::builtin();
    for i in 0..all.len() {
        for j in i + 1..all.len() {
            assert_ne!(
                all[i].grid, all[j].grid,
                "{} vs {}",
                all[i].name, all[j].name
            );
        }
        let again = Maze::generate(all[i].layout, all[i].seed);
        assert_eq!(again, all[i]);
        let other = Maze::generate(all[i].layout, all[i].seed + 100);
        assert_ne!(other.grid, all[i].grid, "{}: seed ignored", all[i].name);
    }
}

fn hand_made() -> Grid {
    // 10 × 10 cells of 1 m; a wall across x = 5 from y = 0 to 6; diagonal pair (2,8), (3,9).
    let mut g = Grid::new(10, 10, 1.0, Vec2::zeros());
    for y in 0..7 {
        g.set((5, y), true);
    }
    g.set((2, 8), true);
    g.set((3, 9), true);
    g
}

#[test]
fn segment_free_on_a_hand_made_grid() {
    let g = hand_made();
    let p = Vec2::new;
    assert!(!g.segment_free(p(1.5, 1.5), p(8.5, 1.5)), "wall blocks");
    assert!(
        !g.segment_free(p(1.5, 1.5), p(8.5, 5.9)),
        "wall blocks a slant"
    );
    assert!(g.segment_free(p(1.5, 7.5), p(8.5, 7.5)), "above the wall");
    assert!(g.segment_free(p(1.5, 1.5), p(4.9, 6.9)), "clear slant");
    assert!(g.segment_free(p(4.5, 4.5), p(4.5, 0.5)), "along the wall");
    // Exactly through the corner (3, 9) between the diagonal pair: blocked.
    assert!(!g.segment_free(p(2.5, 9.5), p(3.5, 8.5)));
    // Through the corner (5, 7) at the wall's tip: touches the wall cell (5, 6).
    assert!(!g.segment_free(p(4.5, 7.5), p(5.5, 6.5)));
    assert!(!g.segment_free(p(4.0, 8.0), p(6.0, 6.0)));
    // Grazing the tip's corner (5, 7) diagonally, without entering the wall cell: blocked.
    assert!(!g.segment_free(p(4.5, 6.5), p(5.5, 7.5)));
    assert!(!g.segment_free(p(5.5, 7.5), p(4.5, 6.5)));
    // Just above the tip: free.
    assert!(g.segment_free(p(4.5, 7.6), p(5.6, 7.1)));
    // Off the grid, or from inside a wall.
    assert!(!g.segment_free(p(1.5, 1.5), p(11.0, 1.5)));
    assert!(!g.segment_free(p(5.5, 0.5), p(5.5, 0.6)));
    assert!(g.segment_free(p(0.5, 0.5), p(0.5, 0.5)));
}

#[test]
fn inflate_keeps_clearance_at_free_centres() {
    let g = hand_made();
    let fat = g.inflate(0.6);
    for y in 0..10 {
        for x in 0..10 {
            let c = (x, y);
            if !fat.is_occupied(c) {
                assert!(g.clearance(g.centre(c), 1.0) >= 0.6, "{c:?}");
            }
        }
    }
    assert!(fat.is_occupied((4, 3)) && fat.is_occupied((6, 6)) && fat.is_occupied((5, 7)));
    assert!(!fat.is_occupied((3, 3)) && !fat.is_occupied((7, 3)));
    assert!(fat.free_cells() < g.free_cells());
}
