//! Maze worlds for exploration missions: 30 m × 30 m occupancy grids at 0.25 m.
//!
//! The thesis's arena is an open 6 m square; homing there is a straight line. These worlds make
//! the way home long and winding (corridors, rooms, a cave), so the distance to the station is a
//! path length that only a planner over what the robot has seen can give. Everything here is
//! generated from a seed and checked: closed outer wall, every free cell reachable from the
//! station, a station with room around it.

use homeward_common::Vec2;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

mod grid;

pub use grid::*;

/// Which kind of maze a world is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MazeLayout {
    /// A perfect maze on a 10 × 10 lattice of 3 m cells, with some walls knocked out for loops.
    Corridors,
    /// Rooms off corridors (a binary space partition), doorways 1.75 m wide.
    Rooms,
    /// Scattered convex and blob obstacles at least 1.25 m apart.
    Cave,
}

/// One world: its grid, where the station is, where the robot starts.
#[derive(Debug, Clone, PartialEq)]
pub struct Maze {
    pub name: String,
    pub layout: MazeLayout,
    pub seed: u64,
    /// The truth: what the lidar sees.
    pub grid: Grid,
    /// m, centre of the charging station; at least [`STATION_CLEARANCE`] from every wall.
    pub station: Vec2,
    /// m, the robot's initial position, about 1 m from the station.
    pub start: Vec2,
}

/// Cells per side (30 m at [`CELL`]).
pub const SIDE: usize = 120;
/// m, grid resolution.
pub const CELL: f64 = 0.25;
/// m, free space around the station.
pub const STATION_CLEARANCE: f64 = 1.5;
/// Outer wall thickness in cells (0.5 m).
const WALL: usize = 2;
/// The station bay, in cells: kept free in every layout so the station has its clearance.
const BAY: Rect = Rect {
    c0: WALL,
    r0: WALL,
    c1: 23,
    r1: 23,
};

/// A half-open rectangle of cells `[c0, c1) × [r0, r1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Rect {
    c0: usize,
    r0: usize,
    c1: usize,
    r1: usize,
}

impl Rect {
    fn width(&self) -> usize {
        self.c1 - self.c0
    }

    fn height(&self) -> usize {
        self.r1 - self.r0
    }

    /// Grown by `k` cells on every side (saturating at 0).
    fn grown(&self, k: usize) -> Rect {
        Rect {
            c0: self.c0.saturating_sub(k),
            r0: self.r0.saturating_sub(k),
            c1: self.c1 + k,
            r1: self.r1 + k,
        }
    }

    fn intersects(&self, o: &Rect) -> bool {
        self.c0 < o.c1 && o.c0 < self.c1 && self.r0 < o.r1 && o.r0 < self.r1
    }
}

fn empty_with_outer_wall() -> Grid {
    let mut g = Grid::new(SIDE, SIDE, CELL, Vec2::zeros());
    for i in 0..SIDE {
        for w in 0..WALL {
            for c in [(i, w), (i, SIDE - 1 - w), (w, i), (SIDE - 1 - w, i)] {
                g.set(c, true);
            }
        }
    }
    g
}

/// Corridors: a recursive-backtracker spanning tree over a 10 × 10 lattice of 3 m cells.
fn corridors(rng: &mut ChaCha8Rng) -> Grid {
    const N: usize = 10;
    const PITCH: usize = SIDE / N;
    // Lattice line i occupies these cells (0.5 m walls; the outer ones are the outer wall).
    let line = |i: usize| -> (usize, usize) {
        match i {
            0 => (0, WALL),
            N => (SIDE - WALL, SIDE),
            _ => (PITCH * i - 1, PITCH * i + 1),
        }
    };
    // The free span between lines i and i + 1.
    let span = |i: usize| (line(i).1, line(i + 1).0);
    let mut g = empty_with_outer_wall();
    for i in 1..N {
        let (a, b) = line(i);
        g.fill_rect(
            Rect {
                c0: a,
                r0: 0,
                c1: b,
                r1: SIDE,
            },
            true,
        );
        g.fill_rect(
            Rect {
                c0: 0,
                r0: a,
                c1: SIDE,
                r1: b,
            },
            true,
        );
    }
    let (open_x, open_y) = lattice_openings::<N>(rng);
    for x in 0..N {
        for y in 0..N {
            if open_x[x][y] {
                let (a, b) = line(x + 1);
                let (r0, r1) = span(y);
                g.fill_rect(
                    Rect {
                        c0: a,
                        r0,
                        c1: b,
                        r1,
                    },
                    false,
                );
            }
            if open_y[x][y] {
                let (a, b) = line(y + 1);
                let (c0, c1) = span(x);
                g.fill_rect(
                    Rect {
                        c0,
                        r0: a,
                        c1,
                        r1: b,
                    },
                    false,
                );
            }
        }
    }
    g
}

/// Which walls of an `N × N` lattice are knocked through: `open_x[x][y]` between cell `(x, y)`
/// and its +x neighbour, `open_y[x][y]` its +y one.
type Openings<const N: usize> = ([[bool; N]; N], [[bool; N]; N]);

/// A recursive-backtracker spanning tree over the lattice, then 14 more walls knocked through
/// so that there is more than one way home.
fn lattice_openings<const N: usize>(rng: &mut ChaCha8Rng) -> Openings<N> {
    let mut visited = [[false; N]; N];
    let mut open_x = [[false; N]; N];
    let mut open_y = [[false; N]; N];
    let mut stack = vec![(0usize, 0usize)];
    visited[0][0] = true;
    while let Some(&(x, y)) = stack.last() {
        let mut options = Vec::with_capacity(4);
        if x + 1 < N && !visited[x + 1][y] {
            options.push((x + 1, y));
        }
        if y + 1 < N && !visited[x][y + 1] {
            options.push((x, y + 1));
        }
        if x > 0 && !visited[x - 1][y] {
            options.push((x - 1, y));
        }
        if y > 0 && !visited[x][y - 1] {
            options.push((x, y - 1));
        }
        let Some(&(nx, ny)) = options.choose(rng) else {
            stack.pop();
            continue;
        };
        if nx != x {
            open_x[x.min(nx)][y] = true;
        } else {
            open_y[x][y.min(ny)] = true;
        }
        visited[nx][ny] = true;
        stack.push((nx, ny));
    }
    // Loops: knock out some of the walls the tree kept.
    let mut closed: Vec<(bool, usize, usize)> = Vec::new();
    for x in 0..N {
        for y in 0..N {
            if x + 1 < N && !open_x[x][y] {
                closed.push((true, x, y));
            }
            if y + 1 < N && !open_y[x][y] {
                closed.push((false, x, y));
            }
        }
    }
    closed.shuffle(rng);
    for &(along_x, x, y) in closed.iter().take(14) {
        if along_x {
            open_x[x][y] = true;
        } else {
            open_y[x][y] = true;
        }
    }
    (open_x, open_y)
}

/// Rooms: a binary space partition whose first two levels are corridors (two walls 2.5 m apart)
/// and whose leaves are rooms; every wall has one or two 1.75 m doorways, and no later wall may
/// butt onto a doorway.
fn rooms(rng: &mut ChaCha8Rng) -> Grid {
    const MIN_ROOM: usize = 14;
    const CORRIDOR: usize = 10;
    let mut g = empty_with_outer_wall();
    let mut walls: Vec<Rect> = Vec::new();
    let mut doors: Vec<Rect> = Vec::new();
    let mut todo = vec![(
        Rect {
            c0: WALL,
            r0: WALL,
            c1: SIDE - WALL,
            r1: SIDE - WALL,
        },
        0usize,
    )];
    while let Some((room, depth)) = todo.pop() {
        let corridor = depth < 2;
        let thick = if corridor { 2 * WALL + CORRIDOR } else { WALL };
        let vertical = splits_vertically(&room, depth, rng);
        let (lo, hi) = if vertical {
            (room.c0, room.c1)
        } else {
            (room.r0, room.r1)
        };
        let len = hi - lo;
        // Rooms up to 7 m may stay whole; larger ones are always split when they can be.
        let splittable = len >= 2 * MIN_ROOM + thick;
        if !splittable || (!corridor && len <= 28 && rng.gen_bool(0.5)) {
            continue;
        }
        // A wall spanning the room across the split axis, at offset s.
        let wall_at = |s: usize| -> Rect {
            if vertical {
                Rect {
                    c0: s,
                    r0: room.r0,
                    c1: s + WALL,
                    r1: room.r1,
                }
            } else {
                Rect {
                    c0: room.c0,
                    r0: s,
                    c1: room.c1,
                    r1: s + WALL,
                }
            }
        };
        let blocks_door = |w: &Rect| doors.iter().any(|d| d.grown(1).intersects(&w.grown(1)));
        let mut candidates: Vec<usize> = (lo + MIN_ROOM..=hi - MIN_ROOM - thick).collect();
        candidates.shuffle(rng);
        let Some(s) = candidates.into_iter().find(|&s| {
            !blocks_door(&wall_at(s)) && (!corridor || !blocks_door(&wall_at(s + thick - WALL)))
        }) else {
            continue;
        };
        let new_walls = if corridor {
            vec![wall_at(s), wall_at(s + thick - WALL)]
        } else {
            vec![wall_at(s)]
        };
        for w in &new_walls {
            // Corridor walls get two doorways, room walls one (or two, 30 %).
            let count = if corridor || rng.gen_bool(0.3) { 2 } else { 1 };
            doors.extend(doorways(rng, w, vertical, count));
        }
        walls.extend(new_walls);
        let (first, second) = halves(&room, vertical, s, thick);
        todo.push((first, depth + 1));
        todo.push((second, depth + 1));
    }
    for w in walls {
        g.fill_rect(w, true);
    }
    for d in doors {
        g.fill_rect(d, false);
    }
    g
}

/// Whether `room` at partition depth `depth` is split by a vertical wall: the first corridor
/// is vertical, the second horizontal, rooms split across their longer side (a coin for a
/// square).
fn splits_vertically(room: &Rect, depth: usize, rng: &mut ChaCha8Rng) -> bool {
    match depth {
        0 => true,
        1 => false,
        _ => match room.width().cmp(&room.height()) {
            std::cmp::Ordering::Greater => true,
            std::cmp::Ordering::Less => false,
            std::cmp::Ordering::Equal => rng.gen_bool(0.5),
        },
    }
}

/// The two parts of `room` either side of a wall (or corridor) `thick` cells wide at `s`.
fn halves(room: &Rect, vertical: bool, s: usize, thick: usize) -> (Rect, Rect) {
    let room = *room;
    if vertical {
        (
            Rect { c1: s, ..room },
            Rect {
                c0: s + thick,
                ..room
            },
        )
    } else {
        (
            Rect { r1: s, ..room },
            Rect {
                r0: s + thick,
                ..room
            },
        )
    }
}

/// Cells, a doorway's width: 7 × 0.25 m = 1.75 m.
const DOOR: usize = 7;

/// Up to `count` doorways in wall `w` (vertical or not), at random places at least a doorway
/// and 1 m apart (20 tries).
fn doorways(rng: &mut ChaCha8Rng, w: &Rect, vertical: bool, count: usize) -> Vec<Rect> {
    let (a, b) = if vertical { (w.r0, w.r1) } else { (w.c0, w.c1) };
    let mut placed: Vec<usize> = Vec::new();
    for _ in 0..20 {
        if placed.len() == count {
            break;
        }
        let p = rng.gen_range(a..=b - DOOR);
        if placed.iter().all(|&q| p.abs_diff(q) >= DOOR + 4) {
            placed.push(p);
        }
    }
    placed
        .into_iter()
        .map(|p| {
            if vertical {
                Rect {
                    c0: w.c0,
                    r0: p,
                    c1: w.c1,
                    r1: p + DOOR,
                }
            } else {
                Rect {
                    c0: p,
                    r0: w.r0,
                    c1: p + DOOR,
                    r1: w.r1,
                }
            }
        })
        .collect()
}

/// Cave: convex polygons and blobs (unions of discs), each at least 1.25 m from every other
/// obstacle, the outer wall and the station bay, so the robot fits between any two.
fn cave(rng: &mut ChaCha8Rng) -> Grid {
    const GAP: f64 = 1.25;
    const WANTED: usize = 45;
    let mut g = empty_with_outer_wall();
    // Cells a new obstacle may not touch.
    let mut keep_out = g.inflate(GAP);
    keep_out.fill_rect(BAY.grown((GAP / CELL) as usize), true);
    let mut placed = 0;
    for _ in 0..2000 {
        if placed == WANTED {
            break;
        }
        let centre = Vec2::new(rng.gen_range(2.0..28.0), rng.gen_range(2.0..28.0));
        let size = rng.gen_range(0.5..1.8);
        let inside: Box<dyn Fn(Vec2) -> bool> = if rng.gen_bool(0.5) {
            // Convex polygon: vertices at sorted angles, radius jittered around `size`.
            let n = rng.gen_range(4..8);
            let mut angles: Vec<f64> = (0..n)
                .map(|_| rng.gen_range(0.0..std::f64::consts::TAU))
                .collect();
            angles.sort_by(f64::total_cmp);
            let verts: Vec<Vec2> = angles
                .iter()
                .map(|&a| centre + Vec2::new(a.cos(), a.sin()) * size * rng.gen_range(0.7..1.3))
                .collect();
            Box::new(move |p: Vec2| {
                (0..verts.len()).all(|i| {
                    let (a, b) = (verts[i], verts[(i + 1) % verts.len()]);
                    let e = b - a;
                    let w = p - a;
                    e.x * w.y - e.y * w.x >= 0.0
                })
            })
        } else {
            // Blob: a few overlapping discs.
            let n = rng.gen_range(1..5);
            let mut discs = vec![(centre, size)];
            for _ in 1..n {
                let a = rng.gen_range(0.0..std::f64::consts::TAU);
                let d = rng.gen_range(0.3..1.0) * size;
                discs.push((
                    centre + Vec2::new(a.cos(), a.sin()) * d,
                    size * rng.gen_range(0.4..0.9),
                ));
            }
            Box::new(move |p: Vec2| discs.iter().any(|&(c, r)| (p - c).norm() <= r))
        };
        let reach = size * 2.4;
        let clamp = |p: Vec2| p.map(|v| v.clamp(0.0, SIDE as f64 * CELL - 1e-9));
        let cells: Vec<Cell> = match (
            g.cell_of(clamp(centre - Vec2::new(reach, reach))),
            g.cell_of(clamp(centre + Vec2::new(reach, reach))),
        ) {
            (Some(lo), Some(hi)) => (lo.1..=hi.1)
                .flat_map(|y| (lo.0..=hi.0).map(move |x| (x, y)))
                .filter(|&c| inside(g.centre(c)))
                .collect(),
            _ => continue,
        };
        if cells.is_empty() || cells.iter().any(|&c| keep_out.is_occupied(c)) {
            continue;
        }
        let mut blob = Grid::new(SIDE, SIDE, CELL, Vec2::zeros());
        for &c in &cells {
            g.set(c, true);
            blob.set(c, true);
        }
        let grown = blob.inflate(GAP);
        for (k, o) in keep_out.occupied.iter_mut().zip(&grown.occupied) {
            *k |= *o;
        }
        placed += 1;
    }
    g
}

impl Maze {
    /// The world of `layout` for `seed`; the same pair always gives the same world.
    pub fn generate(layout: MazeLayout, seed: u64) -> Maze {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut grid = match layout {
            MazeLayout::Corridors => corridors(&mut rng),
            MazeLayout::Rooms => rooms(&mut rng),
            MazeLayout::Cave => cave(&mut rng),
        };
        grid.fill_rect(BAY, false);
        let station = station_in_bay(&grid);
        if let Some(c) = grid.cell_of(station) {
            // Pockets a flood from the station cannot reach are walled in: they could never be
            // explored or left, and the tests demand one connected free space.
            grid.fill_unreachable(c);
        }
        let start = start_near(&grid, station);
        let name = match layout {
            MazeLayout::Corridors => "corridors",
            MazeLayout::Rooms => "rooms",
            MazeLayout::Cave => "cave",
        };
        Maze {
            name: name.to_string(),
            layout,
            seed,
            grid,
            station,
            start,
        }
    }

    /// The built-in worlds, one per layout, with fixed seeds.
    pub fn builtin() -> Vec<Maze> {
        vec![
            Maze::generate(MazeLayout::Corridors, 1),
            Maze::generate(MazeLayout::Rooms, 2),
            Maze::generate(MazeLayout::Cave, 3),
        ]
    }

    /// A debug view, top row first: `#` occupied, `.` free, `S` station, `s` start.
    pub fn to_ascii(&self) -> String {
        let g = &self.grid;
        let mut out = String::with_capacity((g.cols + 1) * g.rows);
        for y in (0..g.rows).rev() {
            for x in 0..g.cols {
                let c = (x, y);
                let ch = if g.cell_of(self.station) == Some(c) {
                    'S'
                } else if g.cell_of(self.start) == Some(c) {
                    's'
                } else if g.is_occupied(c) {
                    '#'
                } else {
                    '.'
                };
                out.push(ch);
            }
            out.push('\n');
        }
        out
    }
}

/// The station: 2 m into the bay from the lower-left corner, or the roomiest bay cell if the
/// layout ever encroached on that point.
fn station_in_bay(grid: &Grid) -> Vec2 {
    let preferred = Vec2::new(2.5, 2.5);
    if grid.clearance(preferred, STATION_CLEARANCE) >= STATION_CLEARANCE {
        return preferred;
    }
    let mut best = (preferred, -1.0);
    for y in BAY.r0..BAY.r1 {
        for x in BAY.c0..BAY.c1 {
            let p = grid.centre((x, y));
            let c = grid.clearance(p, 3.0);
            if c > best.1 {
                best = (p, c);
            }
        }
    }
    best.0
}

/// The start: 1 m from the station in the first of eight directions that leaves 0.5 m of room.
fn start_near(grid: &Grid, station: Vec2) -> Vec2 {
    (0..8)
        .map(|k| {
            let a = k as f64 * std::f64::consts::FRAC_PI_4;
            station + Vec2::new(a.cos(), a.sin())
        })
        .find(|&p| grid.clearance(p, 0.5) >= 0.5)
        .unwrap_or(station)
}

#[cfg(test)]
mod tests;
