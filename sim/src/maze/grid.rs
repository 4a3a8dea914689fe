//! The occupancy grid: cells, obstacles, distances and paths over the 8-neighbour lattice.

use super::*;

/// A grid cell as `(col, row)`; col grows with x, row with y.
pub type Cell = (usize, usize);

/// The 8-neighbour steps, straight ones first.
pub(super) const STEPS: [(i64, i64); 8] = [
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
pub(super) fn step_length(dx: i64, dy: i64) -> f64 {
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
    pub(super) occupied: Vec<bool>,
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
    pub(super) fn fill_unreachable(&mut self, seed: Cell) -> usize {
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
    pub(super) fn fill_rect(&mut self, r: Rect, occupied: bool) {
        for y in r.r0..r.r1.min(self.rows) {
            for x in r.c0..r.c1.min(self.cols) {
                self.set((x, y), occupied);
            }
        }
    }
}
