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

/// A grid cell as `(col, row)`; col grows with x, row with y.
pub type Cell = (usize, usize);

/// The 8-neighbour steps, straight ones first.
const STEPS: [(i64, i64); 8] = [
    (1, 0),
    (0, 1),
    (-1, 0),
    (0, -1),
    (1, 1),
    (-1, 1),
    (-1, -1),
    (1, -1),
];

/// Cells, length of the step `(dx, dy)` of [`STEPS`].
fn step_length(dx: i64, dy: i64) -> f64 {
    if dx != 0 && dy != 0 {
        std::f64::consts::SQRT_2
    } else {
        1.0
    }
}

/// An occupancy grid: `cols × rows` square cells of side `cell` m from `origin` (lower-left).
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    pub cols: usize,
    pub rows: usize,
    /// m, side of one cell.
    pub cell: f64,
    /// m, lower-left corner of cell (0, 0).
    pub origin: Vec2,
    occupied: Vec<bool>,
}

/// Visit the cells a segment crosses, in order (Amanatides & Woo), until `visit` returns false.
///
/// With `corners`, a segment that passes exactly through a grid corner also visits the two cells
/// sharing that corner, so that a line cannot slip between two diagonal occupied cells (the same
/// rule as the planner's "no corner cutting"). Returns false when stopped by `visit` or when the
/// segment leaves the grid.
#[allow(clippy::too_many_arguments)]
pub(crate) fn walk_cells(
    cols: usize,
    rows: usize,
    cell: f64,
    origin: Vec2,
    a: Vec2,
    b: Vec2,
    corners: bool,
    mut visit: impl FnMut(Cell) -> bool,
) -> bool {
    let p = (a - origin) / cell;
    let q = (b - origin) / cell;
    if !(p.x.is_finite() && p.y.is_finite() && q.x.is_finite() && q.y.is_finite()) {
        return false;
    }
    let inside = |x: i64, y: i64| x >= 0 && y >= 0 && (x as usize) < cols && (y as usize) < rows;
    let (mut ix, mut iy) = (p.x.floor() as i64, p.y.floor() as i64);
    let (ex, ey) = (q.x.floor() as i64, q.y.floor() as i64);
    let d = q - p;
    let axis = |d: f64, p: f64, i: i64| -> (i64, f64, f64) {
        if d > 0.0 {
            (1, (i as f64 + 1.0 - p) / d, 1.0 / d)
        } else if d < 0.0 {
            (-1, (p - i as f64) / -d, -1.0 / d)
        } else {
            (0, f64::INFINITY, f64::INFINITY)
        }
    };
    let (sx, mut tx, dtx) = axis(d.x, p.x, ix);
    let (sy, mut ty, dty) = axis(d.y, p.y, iy);
    // A segment crosses at most |Δcol| + |Δrow| + 1 cells; the bound only guards rounding.
    let limit = (ex - ix).unsigned_abs() + (ey - iy).unsigned_abs() + 4;
    for _ in 0..limit {
        if !inside(ix, iy) || !visit((ix as usize, iy as usize)) {
            return false;
        }
        if (ix, iy) == (ex, ey) || tx.min(ty) > 1.0 {
            return true;
        }
        if corners && (tx - ty).abs() <= 1e-12 {
            for (x, y) in [(ix + sx, iy), (ix, iy + sy)] {
                if !inside(x, y) || !visit((x as usize, y as usize)) {
                    return false;
                }
            }
            ix += sx;
            iy += sy;
            tx += dtx;
            ty += dty;
        } else if tx < ty {
            ix += sx;
            tx += dtx;
        } else {
            iy += sy;
            ty += dty;
        }
    }
    true
}

impl Grid {
    /// An all-free grid.
    pub fn new(cols: usize, rows: usize, cell: f64, origin: Vec2) -> Self {
        Self {
            cols,
            rows,
            cell,
            origin,
            occupied: vec![false; cols * rows],
        }
    }

    /// Row-major index of `c` (the caller guarantees `c` is inside).
    pub fn index(&self, c: Cell) -> usize {
        c.1 * self.cols + c.0
    }

    /// The cell of a row-major index.
    pub fn cell_at(&self, index: usize) -> Cell {
        (index % self.cols, index / self.cols)
    }

    pub fn contains(&self, c: Cell) -> bool {
        c.0 < self.cols && c.1 < self.rows
    }

    /// The cell holding `p`, if `p` is on the grid.
    pub fn cell_of(&self, p: Vec2) -> Option<Cell> {
        let q = (p - self.origin) / self.cell;
        if !(q.x.is_finite() && q.y.is_finite()) || q.x < 0.0 || q.y < 0.0 {
            return None;
        }
        let c = (q.x.floor() as usize, q.y.floor() as usize);
        self.contains(c).then_some(c)
    }

    /// m, centre of cell `c`.
    pub fn centre(&self, c: Cell) -> Vec2 {
        self.origin + Vec2::new(c.0 as f64 + 0.5, c.1 as f64 + 0.5) * self.cell
    }

    /// Whether `c` is occupied; cells off the grid count as occupied.
    pub fn is_occupied(&self, c: Cell) -> bool {
        !self.contains(c) || self.occupied[self.index(c)]
    }

    /// Set a cell; cells off the grid are ignored.
    pub fn set(&mut self, c: Cell, occupied: bool) {
        if self.contains(c) {
            let i = self.index(c);
            self.occupied[i] = occupied;
        }
    }

    /// Whether the point `p` is in an occupied cell or off the grid.
    pub fn occupied_at(&self, p: Vec2) -> bool {
        self.cell_of(p).is_none_or(|c| self.is_occupied(c))
    }

    /// A copy where every cell whose centre is closer than `radius` m to an occupied cell (to its
    /// square, not its centre) or to the grid's edge is occupied too: a point at the centre of a
    /// cell left free has at least `radius` m of clearance.
    pub fn inflate(&self, radius: f64) -> Grid {
        let mut out = self.clone();
        if radius.is_nan() || radius <= 0.0 {
            return out;
        }
        let offsets = self.inflation_offsets(radius);
        for (i, &occ) in self.occupied.iter().enumerate() {
            if !occ {
                // Off the grid counts as occupied, so the edge blocks like a wall.
                if self.near_edge(i, radius) {
                    out.occupied[i] = true;
                }
                continue;
            }
            for j in self.covered_by(i, &offsets) {
                out.occupied[j] = true;
            }
        }
        out
    }

    /// The cell offsets `(dx, dy)` whose centres are closer than `radius` m to a cell's square:
    /// what an occupied cell blocks in [`Grid::inflate`].
    pub fn inflation_offsets(&self, radius: f64) -> Vec<(i64, i64)> {
        let k = (radius / self.cell).ceil() as i64 + 1;
        let mut offsets = Vec::new();
        for dy in -k..=k {
            for dx in -k..=k {
                let gx = (dx.abs() as f64 - 0.5).max(0.0) * self.cell;
                let gy = (dy.abs() as f64 - 0.5).max(0.0) * self.cell;
                if gx.hypot(gy) < radius {
                    offsets.push((dx, dy));
                }
            }
        }
        offsets
    }

    /// The cells (indices) an occupied cell `index` blocks with `offsets`, on the grid.
    pub fn covered_by<'a>(
        &'a self,
        index: usize,
        offsets: &'a [(i64, i64)],
    ) -> impl Iterator<Item = usize> + 'a {
        let (c, r) = self.cell_at(index);
        offsets.iter().filter_map(move |&(dx, dy)| {
            let (x, y) = (c as i64 + dx, r as i64 + dy);
            let on = x >= 0 && y >= 0 && (x as usize) < self.cols && (y as usize) < self.rows;
            on.then(|| y as usize * self.cols + x as usize)
        })
    }

    /// Whether the centre of cell `index` is closer than `radius` m to the grid's edge.
    pub fn near_edge(&self, index: usize, radius: f64) -> bool {
        let (c, r) = self.cell_at(index);
        let to_edge = [c, r, self.cols - 1 - c, self.rows - 1 - r]
            .into_iter()
            .min()
            .unwrap_or(0) as f64
            + 0.5;
        to_edge * self.cell < radius
    }

    /// Whether no cell the segment `a`–`b` touches is occupied (exact traversal; a segment through
    /// a corner between two cells touches both).
    pub fn segment_free(&self, a: Vec2, b: Vec2) -> bool {
        walk_cells(
            self.cols,
            self.rows,
            self.cell,
            self.origin,
            a,
            b,
            true,
            |c| !self.occupied[self.index(c)],
        )
    }

    pub fn free_cells(&self) -> usize {
        self.occupied.iter().filter(|&&o| !o).count()
    }

    /// m², area of one cell.
    pub fn cell_area(&self) -> f64 {
        self.cell * self.cell
    }

    /// The 8 neighbours of `c` on the grid, in a fixed order, with their step length in cells.
    pub(crate) fn neighbours8(&self, c: Cell) -> impl Iterator<Item = (Cell, f64)> + '_ {
        STEPS.iter().filter_map(move |&(dx, dy)| {
            let (x, y) = (c.0 as i64 + dx, c.1 as i64 + dy);
            let n = (x as usize, y as usize);
            (x >= 0 && y >= 0 && self.contains(n)).then(|| (n, step_length(dx, dy)))
        })
    }

    /// The free 8-neighbours reachable without cutting the corner of an occupied cell, in the
    /// order of [`Grid::neighbours8`]. Collected in place: the planners' searches call this for
    /// every cell they settle.
    pub(crate) fn passable_moves(&self, c: Cell) -> impl Iterator<Item = (Cell, f64)> {
        let (cols, rows) = (self.cols as i64, self.rows as i64);
        let blocked = |x: i64, y: i64| {
            x < 0 || y < 0 || x >= cols || y >= rows || self.occupied[(y * cols + x) as usize]
        };
        let (cx, cy) = (c.0 as i64, c.1 as i64);
        let mut moves = [((0, 0), 0.0); 8];
        let mut n = 0;
        for &(dx, dy) in &STEPS {
            let (x, y) = (cx + dx, cy + dy);
            let corner_cut = dx != 0 && dy != 0 && (blocked(x, cy) || blocked(cx, y));
            if !blocked(x, y) && !corner_cut {
                moves[n] = ((x as usize, y as usize), step_length(dx, dy));
                n += 1;
            }
        }
        moves.into_iter().take(n)
    }

    /// Calls `visit(j, step)` for each of [`Grid::passable_moves`] of the cell at row-major index
    /// `i`, as indices, in another order: each axis neighbour is looked at once and reused for
    /// the corner rule of the two diagonals beside it (the cost-to-go search calls this for
    /// every cell it settles).
    #[inline]
    pub(crate) fn for_each_passable_move(&self, i: usize, mut visit: impl FnMut(usize, f64)) {
        let (cols, rows) = (self.cols, self.rows);
        let (x, y) = (i % cols, i / cols);
        let free = |j: usize| !self.occupied[j];
        let west = x > 0 && free(i - 1);
        let east = x + 1 < cols && free(i + 1);
        let south = y > 0 && free(i - cols);
        let north = y + 1 < rows && free(i + cols);
        let d = std::f64::consts::SQRT_2;
        if east {
            visit(i + 1, 1.0);
        }
        if north {
            visit(i + cols, 1.0);
        }
        if west {
            visit(i - 1, 1.0);
        }
        if south {
            visit(i - cols, 1.0);
        }
        // A diagonal needs both axis cells beside it free, and its own.
        if north && east && free(i + cols + 1) {
            visit(i + cols + 1, d);
        }
        if north && west && free(i + cols - 1) {
            visit(i + cols - 1, d);
        }
        if south && west && free(i - cols - 1) {
            visit(i - cols - 1, d);
        }
        if south && east && free(i - cols + 1) {
            visit(i - cols + 1, d);
        }
    }

    /// m, distance from `p` to the nearest occupied cell (or the grid's edge), capped at `max`.
    pub fn clearance(&self, p: Vec2, max: f64) -> f64 {
        let q = (p - self.origin) / self.cell;
        let edge =
            q.x.min(q.y)
                .min(self.cols as f64 - q.x)
                .min(self.rows as f64 - q.y)
                * self.cell;
        let mut best = edge.clamp(0.0, max);
        let k = (max / self.cell).ceil() as i64 + 1;
        let (cx, cy) = (q.x.floor() as i64, q.y.floor() as i64);
        for y in (cy - k).max(0)..=(cy + k).min(self.rows as i64 - 1) {
            for x in (cx - k).max(0)..=(cx + k).min(self.cols as i64 - 1) {
                if !self.is_occupied((x as usize, y as usize)) {
                    continue;
                }
                let gx = (x as f64 - q.x).max(q.x - (x + 1) as f64).max(0.0);
                let gy = (y as f64 - q.y).max(q.y - (y + 1) as f64).max(0.0);
                best = best.min(gx.hypot(gy) * self.cell);
            }
        }
        best
    }

    /// 4-connected flood fill of the free cells from `seed`; `true` for every cell reached.
    pub(crate) fn flood(&self, seed: Cell) -> Vec<bool> {
        let mut seen = vec![false; self.occupied.len()];
        if self.is_occupied(seed) {
            return seen;
        }
        let mut queue = VecDeque::from([seed]);
        seen[self.index(seed)] = true;
        while let Some(c) = queue.pop_front() {
            for (n, len) in self.neighbours8(c) {
                let i = self.index(n);
                if len == 1.0 && !seen[i] && !self.occupied[i] {
                    seen[i] = true;
                    queue.push_back(n);
                }
            }
        }
        seen
    }

    /// Fill every free cell a 4-connected walk from `seed` cannot reach; returns how many.
    fn fill_unreachable(&mut self, seed: Cell) -> usize {
        let seen = self.flood(seed);
        let mut filled = 0;
        for (occ, reached) in self.occupied.iter_mut().zip(seen) {
            if !*occ && !reached {
                *occ = true;
                filled += 1;
            }
        }
        filled
    }

    /// Set every cell of the half-open rectangle `[c0, c1) × [r0, r1)`.
    fn fill_rect(&mut self, r: Rect, occupied: bool) {
        for y in r.r0..r.r1.min(self.rows) {
            for x in r.c0..r.c1.min(self.cols) {
                self.set((x, y), occupied);
            }
        }
    }
}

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
    // Edges: (cell, +x neighbour) and (cell, +y neighbour); `open` once knocked through.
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
    // Loops: knock out some of the walls the tree kept, so there is more than one way home.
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

/// Rooms: a binary space partition whose first two levels are corridors (two walls 2.5 m apart)
/// and whose leaves are rooms; every wall has one or two 1.75 m doorways, and no later wall may
/// butt onto a doorway.
fn rooms(rng: &mut ChaCha8Rng) -> Grid {
    const MIN_ROOM: usize = 14;
    const CORRIDOR: usize = 10;
    const DOOR: usize = 7;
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
        let vertical = match depth {
            0 => true,
            1 => false,
            _ => match room.width().cmp(&room.height()) {
                std::cmp::Ordering::Greater => true,
                std::cmp::Ordering::Less => false,
                std::cmp::Ordering::Equal => rng.gen_bool(0.5),
            },
        };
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
            let (a, b) = if vertical { (w.r0, w.r1) } else { (w.c0, w.c1) };
            let count = if corridor || rng.gen_bool(0.3) { 2 } else { 1 };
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
            for p in placed {
                doors.push(if vertical {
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
                });
            }
        }
        walls.extend(new_walls);
        let (first, second) = if vertical {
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
        };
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
mod tests {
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
}
