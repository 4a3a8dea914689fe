//! Path planning on occupancy grids: A*, line-of-sight shortening, and the homing planner.
//!
//! In a maze the way home is not the straight line the arena's safety function assumes; its
//! length is what the energy budget must cover. [`HomingPlanner`] plans that way over what the
//! robot has actually seen (a cell never observed is not assumed free), with the robot's clearance
//! added around known walls.

use super::explore::Knowledge;
use super::maze::{Cell, Grid};
use homeward_common::Vec2;
use std::cell::RefCell;
use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

/// A queue entry of A*, as one integer key the max-heap pops in order: the lowest `f` first,
/// then the deepest (highest `g`, which heads straight for the goal among equals), then the
/// lowest index. `f` and `g` are non-negative, so their bits order as their values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Open(Reverse<(u64, u64, usize)>);

impl Open {
    fn new(f: f64, g: f64, index: usize) -> Self {
        Self(Reverse((f.to_bits(), !g.to_bits(), index)))
    }

    fn index(self) -> usize {
        (self.0).0 .2
    }
}

/// Octile distance in cells: exact on an empty 8-connected grid, so admissible and consistent.
fn octile(a: Cell, b: Cell) -> f64 {
    let dx = a.0.abs_diff(b.0) as f64;
    let dy = a.1.abs_diff(b.1) as f64;
    dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy)
}

/// Cells from `start` to `goal` through free cells, 8-connected without cutting an occupied
/// corner; `None` when either is occupied or off the grid, or no way exists.
pub fn astar_cells(grid: &Grid, start: Cell, goal: Cell) -> Option<Vec<Cell>> {
    if grid.is_occupied(start) || grid.is_occupied(goal) {
        return None;
    }
    thread_local! {
        /// The search's buffers, kept between searches (allocating them was the search's
        /// largest cost after the queue on a maze's grid).
        static SCRATCH: RefCell<AstarScratch> = RefCell::default();
    }
    SCRATCH.with_borrow_mut(|scratch| astar_in(scratch, grid, start, goal))
}

#[derive(Default)]
struct AstarScratch {
    g: Vec<f64>,
    parent: Vec<usize>,
    closed: Vec<bool>,
    open: BinaryHeap<Open>,
}

fn astar_in(scratch: &mut AstarScratch, grid: &Grid, start: Cell, goal: Cell) -> Option<Vec<Cell>> {
    let n = grid.cols * grid.rows;
    let AstarScratch {
        g,
        parent,
        closed,
        open,
    } = scratch;
    g.clear();
    g.resize(n, f64::INFINITY);
    parent.clear();
    parent.resize(n, usize::MAX);
    closed.clear();
    closed.resize(n, false);
    open.clear();
    let (s, t) = (grid.index(start), grid.index(goal));
    g[s] = 0.0;
    open.push(Open::new(octile(start, goal), 0.0, s));
    while let Some(entry) = open.pop() {
        let index = entry.index();
        if closed[index] {
            continue;
        }
        if index == t {
            let mut cells = vec![goal];
            let mut i = t;
            while i != s {
                i = parent[i];
                cells.push(grid.cell_at(i));
            }
            cells.reverse();
            return Some(cells);
        }
        closed[index] = true;
        let c = grid.cell_at(index);
        for (m, len) in grid.passable_moves(c) {
            let j = grid.index(m);
            let gj = g[index] + len;
            if !closed[j] && gj < g[j] {
                g[j] = gj;
                parent[j] = index;
                open.push(Open::new(gj + octile(m, goal), gj, j));
            }
        }
    }
    None
}

/// Path from `from` to `to` on `grid` (8-connected A*, no corner cutting): the centres of the
/// cells on the way, with the first replaced by `from` and the last by `to` exactly.
pub fn astar(grid: &Grid, from: Vec2, to: Vec2) -> Option<Vec<Vec2>> {
    let cells = astar_cells(grid, grid.cell_of(from)?, grid.cell_of(to)?)?;
    let mut path: Vec<Vec2> = cells.iter().map(|&c| grid.centre(c)).collect();
    if path.len() == 1 {
        path.push(to);
    }
    path[0] = from;
    let last = path.len() - 1;
    path[last] = to;
    Some(path)
}

/// m, cost to reach every cell from `start` over `grid` with the A* moves (∞ where unreachable),
/// in row-major order. The explorer ranks frontiers by it.
///
/// Each cell's cost is the least over its neighbours of their cost plus the step: the one
/// solution of those equations (steps are positive), whatever order the cells are settled in,
/// so a bucket queue does what a heap would, in constant time per cell. A bucket is one cell
/// wide, the shortest step, so a cell never improves another of its own bucket; where rounding
/// says otherwise the improved cell is simply settled again.
pub fn distances(grid: &Grid, start: Cell) -> Vec<f64> {
    CostToGo::default().search(grid, start).to_vec()
}

/// The buffers of [`distances`], kept from one search to the next: on a maze's grid, allocating
/// them afresh (and faulting their pages in) was a tenth of a run.
#[derive(Debug, Clone, Default)]
pub struct CostToGo {
    dist: Vec<f64>,
    open: Buckets,
}

impl CostToGo {
    /// [`distances`] from `start` over `grid`, into the kept buffers.
    pub fn search(&mut self, grid: &Grid, start: Cell) -> &[f64] {
        let dist = &mut self.dist;
        dist.clear();
        dist.resize(grid.cols * grid.rows, f64::INFINITY);
        if grid.is_occupied(start) {
            return dist;
        }
        let s = grid.index(start);
        dist[s] = 0.0;
        let open = &mut self.open;
        open.reset(grid.cell);
        open.push(0.0, s);
        while let Some((d, index)) = open.pop() {
            if d > dist[index] {
                continue;
            }
            grid.for_each_passable_move(index, |j, len| {
                let dj = d + len * grid.cell;
                if dj < dist[j] {
                    dist[j] = dj;
                    open.push(dj, j);
                }
            });
        }
        dist
    }
}

/// A monotone bucket queue over non-negative costs: bucket `⌊cost / width⌋`, kept in a ring of
/// four (a step of at most √2 widths lands at most two buckets ahead).
#[derive(Debug, Clone, Default)]
struct Buckets {
    width: f64,
    ring: [Vec<(f64, usize)>; 4],
    /// The bucket being emptied.
    current: usize,
    queued: usize,
}

impl Buckets {
    /// Empty, with buckets `width` wide (the buffers kept).
    fn reset(&mut self, width: f64) {
        self.width = width;
        self.ring.iter_mut().for_each(Vec::clear);
        self.current = 0;
        self.queued = 0;
    }

    fn push(&mut self, cost: f64, index: usize) {
        // Never behind the bucket being emptied, never a full ring ahead: any order is correct
        // (see `distances`), this keeps it nearly Dijkstra's.
        let b = ((cost / self.width) as usize).clamp(self.current, self.current + 3);
        self.ring[b % 4].push((cost, index));
        self.queued += 1;
    }

    fn pop(&mut self) -> Option<(f64, usize)> {
        while self.queued > 0 {
            if let Some(e) = self.ring[self.current % 4].pop() {
                self.queued -= 1;
                return Some(e);
            }
            self.current += 1;
        }
        None
    }
}

/// Line-of-sight shortening: from each kept point, jump to the furthest later point the straight
/// segment reaches through free cells (the next point when none does). Keeps both endpoints and,
/// by the triangle inequality, never lengthens the path.
pub fn shorten(grid: &Grid, path: &[Vec2]) -> Vec<Vec2> {
    let Some(&first) = path.first() else {
        return Vec::new();
    };
    let mut out = vec![first];
    let mut i = 0;
    while i + 1 < path.len() {
        let j = (i + 2..path.len())
            .rev()
            .find(|&j| grid.segment_free(path[i], path[j]))
            .unwrap_or(i + 1);
        out.push(path[j]);
        i = j;
    }
    out
}

/// m, length of a polyline.
pub fn path_length(path: &[Vec2]) -> f64 {
    path.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// The passable cell nearest to `p` by a walk over cells `knowledge` holds free (breadth first,
/// the Euclidean nearest among the first ring that has one): where a robot pushed into an
/// inflated cell rejoins the plannable space.
pub fn nearest_passable(passable: &Grid, knowledge: &Knowledge, p: Vec2) -> Option<Cell> {
    let start = passable.cell_of(p)?;
    if !passable.is_occupied(start) {
        return Some(start);
    }
    let mut depth = vec![usize::MAX; passable.cols * passable.rows];
    depth[passable.index(start)] = 0;
    let mut queue = VecDeque::from([start]);
    let mut best: Option<(usize, f64, Cell)> = None;
    while let Some(c) = queue.pop_front() {
        let d = depth[passable.index(c)];
        if best.is_some_and(|(bd, _, _)| d > bd) {
            break;
        }
        for (n, len) in passable.neighbours8(c) {
            let j = passable.index(n);
            if len != 1.0 || depth[j] != usize::MAX || !knowledge.is_free(n) {
                continue;
            }
            depth[j] = d + 1;
            if passable.is_occupied(n) {
                queue.push_back(n);
            } else {
                let e = (passable.centre(n) - p).norm();
                if best.is_none_or(|(_, be, _)| e < be) {
                    best = Some((d + 1, e, n));
                }
            }
        }
    }
    best.map(|(_, _, c)| c)
}

/// Plans the way home over what a robot knows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HomingPlanner {
    /// m, kept from every known wall: robot radius plus margin. Default 0.35.
    pub clearance: f64,
}

impl Default for HomingPlanner {
    fn default() -> Self {
        Self { clearance: 0.35 }
    }
}

impl HomingPlanner {
    /// A path from `from` (first point, exactly) to `goal` (last point, exactly) through cells
    /// `knowledge` holds free, at least `clearance` from known walls; unknown cells are
    /// impassable. When `from` or `goal` sits inside the clearance band, the search starts or
    /// ends at the nearest passable cell. At least two points, no consecutive duplicates (except
    /// `[from, goal]` when the two coincide).
    pub fn plan(&self, knowledge: &Knowledge, from: Vec2, goal: Vec2) -> Option<Vec<Vec2>> {
        let passable = knowledge.passable_grid(self.clearance);
        let s = nearest_passable(&passable, knowledge, from)?;
        let t = nearest_passable(&passable, knowledge, goal)?;
        let cells = astar_cells(&passable, s, t)?;
        let mut path = Vec::with_capacity(cells.len() + 2);
        path.push(from);
        path.extend(cells.iter().map(|&c| passable.centre(c)));
        path.push(goal);
        // The robot's own cell and the station's stand for themselves: drop their centres.
        if passable.cell_of(from) == Some(s) {
            path.remove(1);
        }
        if passable.cell_of(goal) == Some(t) && path.len() > 2 {
            path.remove(path.len() - 2);
        }
        let mut path = shorten(&passable, &path);
        path.dedup();
        if path.len() < 2 {
            return Some(vec![from, goal]);
        }
        Some(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explore::CellKnowledge;
    use crate::maze::Maze;

    /// The free cell nearest the upper-right corner.
    fn far_corner(grid: &Grid) -> Vec2 {
        (0..grid.cols * grid.rows)
            .map(|i| grid.cell_at(i))
            .filter(|&c| !grid.is_occupied(c))
            .max_by_key(|&(x, y)| (x + y, x))
            .map(|c| grid.centre(c))
            .expect("a free cell")
    }

    fn adjacent(grid: &Grid, a: Vec2, b: Vec2) -> bool {
        match (grid.cell_of(a), grid.cell_of(b)) {
            (Some(p), Some(q)) => p != q && p.0.abs_diff(q.0) <= 1 && p.1.abs_diff(q.1) <= 1,
            _ => false,
        }
    }

    /// The cost-to-go by a binary heap over `passable_moves` (the definition, and what the
    /// campaigns' records were made with).
    fn heap_distances(grid: &Grid, start: Cell) -> Vec<f64> {
        use std::cmp::Reverse;
        use std::collections::BinaryHeap;
        let mut dist = vec![f64::INFINITY; grid.cols * grid.rows];
        if grid.is_occupied(start) {
            return dist;
        }
        dist[grid.index(start)] = 0.0;
        let mut open = BinaryHeap::from([Reverse((0u64, grid.index(start)))]);
        while let Some(Reverse((bits, i))) = open.pop() {
            if f64::from_bits(bits) > dist[i] {
                continue;
            }
            for (m, len) in grid.passable_moves(grid.cell_at(i)) {
                let j = grid.index(m);
                let d = dist[i] + len * grid.cell;
                if d < dist[j] {
                    dist[j] = d;
                    open.push(Reverse((d.to_bits(), j)));
                }
            }
        }
        dist
    }

    #[test]
    fn the_bucket_queue_gives_the_heaps_costs_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for case in 0..300 {
            let (cols, rows) = (rng.gen_range(1..60), rng.gen_range(1..60));
            let cell = [0.05, 0.1, 0.25, 1.0 / 3.0][case % 4];
            let mut g = Grid::new(cols, rows, cell, Vec2::new(-1.0, 2.0));
            let density = rng.gen_range(0.0..0.5);
            for i in 0..cols * rows {
                g.set(g.cell_at(i), rng.gen_bool(density));
            }
            for i in 0..cols * rows {
                let mut fast: Vec<(usize, u64)> = Vec::new();
                g.for_each_passable_move(i, |j, l| fast.push((j, l.to_bits())));
                let mut slow: Vec<(usize, u64)> = g
                    .passable_moves(g.cell_at(i))
                    .map(|(m, l)| (g.index(m), l.to_bits()))
                    .collect();
                fast.sort_unstable();
                slow.sort_unstable();
                assert_eq!(fast, slow, "case {case}, cell {i}");
            }
            let start = g.cell_at(rng.gen_range(0..cols * rows));
            let (fast, slow) = (distances(&g, start), heap_distances(&g, start));
            let bits = |v: &[f64]| v.iter().map(|d| d.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&fast), bits(&slow), "case {case}");
        }
    }

    #[test]
    fn astar_crosses_every_builtin_maze() {
        for m in Maze::builtin() {
            let g = &m.grid;
            let goal = far_corner(g);
            let path = astar(g, m.start, goal).expect("a path");
            assert_eq!(path[0], m.start);
            assert_eq!(*path.last().expect("non-empty"), goal);
            assert!(path.iter().all(|&p| !g.occupied_at(p)), "{}", m.name);
            for w in path.windows(2) {
                assert!(
                    adjacent(g, w[0], w[1]),
                    "{}: {:?} → {:?}",
                    m.name,
                    w[0],
                    w[1]
                );
            }
            // A maze: the way is much longer than the straight line.
            let straight = (goal - m.start).norm();
            let len = path_length(&path);
            assert!(len >= straight, "{}", m.name);
            let short = shorten(g, &path);
            assert_eq!(short[0], m.start);
            assert_eq!(*short.last().expect("non-empty"), goal);
            assert!(path_length(&short) <= len + 1e-9, "{}", m.name);
            assert!(short.len() < path.len(), "{}: nothing shortened", m.name);
            for w in short.windows(2) {
                assert!(g.segment_free(w[0], w[1]), "{}", m.name);
            }
        }
    }

    #[test]
    fn astar_fails_when_the_goal_is_walled_off() {
        let mut g = Grid::new(20, 20, 0.5, Vec2::zeros());
        for i in 10..15 {
            g.set((i, 10), true);
            g.set((i, 14), true);
            g.set((10, i), true);
            g.set((14, i), true);
        }
        let inside = g.centre((12, 12));
        assert!(astar(&g, Vec2::new(1.0, 1.0), inside).is_none());
        // One diagonal gap in the corner is not a way in either (no corner cutting).
        g.set((14, 14), false);
        g.set((13, 14), true);
        g.set((14, 13), true);
        assert!(astar(&g, Vec2::new(1.0, 1.0), inside).is_none());
        g.set((13, 14), false);
        let path = astar(&g, Vec2::new(1.0, 1.0), inside).expect("door open");
        assert!(path.iter().any(|&p| g.cell_of(p) == Some((13, 14))));
        assert!(astar(&g, Vec2::new(1.0, 1.0), g.centre((10, 10))).is_none());
        assert!(astar(&g, Vec2::new(-1.0, 1.0), inside).is_none());
    }

    #[test]
    fn astar_takes_the_octile_shortest_way() {
        let g = Grid::new(10, 10, 1.0, Vec2::zeros());
        let path = astar(&g, Vec2::new(0.5, 0.5), Vec2::new(9.5, 3.5)).expect("open grid");
        assert!((path_length(&path) - (6.0 + 3.0 * std::f64::consts::SQRT_2)).abs() < 1e-9);
        assert_eq!(
            astar(&g, Vec2::new(0.2, 0.2), Vec2::new(0.7, 0.7)).map(|p| p.len()),
            Some(2)
        );
        let d = distances(&g, (0, 0));
        assert!((d[g.index((9, 3))] - path_length(&path)).abs() < 1e-9);
    }

    #[test]
    fn shorten_handles_short_paths() {
        let g = Grid::new(4, 4, 1.0, Vec2::zeros());
        assert!(shorten(&g, &[]).is_empty());
        let one = [Vec2::new(1.0, 1.0)];
        assert_eq!(shorten(&g, &one), one.to_vec());
        let line = [
            Vec2::new(0.5, 0.5),
            Vec2::new(1.5, 1.5),
            Vec2::new(3.5, 3.5),
        ];
        assert_eq!(shorten(&g, &line), vec![line[0], line[2]]);
    }

    /// Knowledge of a whole maze, as if it had been fully explored.
    fn omniscient(m: &Maze) -> Knowledge {
        let mut k = Knowledge::new(&m.grid);
        for i in 0..m.grid.cols * m.grid.rows {
            let c = m.grid.cell_at(i);
            let state = if m.grid.is_occupied(c) {
                CellKnowledge::Occupied
            } else {
                CellKnowledge::Free
            };
            k.set(c, state);
        }
        k
    }

    #[test]
    fn homing_plans_over_known_free_space_with_clearance() {
        let planner = HomingPlanner::default();
        for m in Maze::builtin() {
            let k = omniscient(&m);
            let from = far_corner(&m.grid);
            let path = planner.plan(&k, from, m.station).expect("a way home");
            assert_eq!(path[0], from);
            assert_eq!(*path.last().expect("non-empty"), m.station);
            assert!(path.windows(2).all(|w| w[0] != w[1]));
            // Away from the ends, every segment keeps the clearance from walls.
            let passable = k.passable_grid(planner.clearance);
            for w in path[1..path.len() - 1].windows(2) {
                assert!(passable.segment_free(w[0], w[1]), "{}", m.name);
            }
            for w in path.windows(2) {
                assert!(m.grid.segment_free(w[0], w[1]), "{}", m.name);
            }
            assert!(path_length(&path) > (m.station - from).norm());
        }
    }

    #[test]
    fn homing_knows_only_what_was_seen() {
        let m = Maze::generate(crate::maze::MazeLayout::Corridors, 1);
        let planner = HomingPlanner::default();
        let mut k = Knowledge::new(&m.grid);
        k.mark_free_disc(m.station, 1.2);
        let near = m.station + Vec2::new(0.8, 0.3);
        let path = planner
            .plan(&k, near, m.station)
            .expect("inside the known disc");
        assert_eq!(path, vec![near, m.station]);
        assert!(planner.plan(&k, far_corner(&m.grid), m.station).is_none());
        // Already home: the two points still make a path.
        assert!(planner
            .plan(&k, m.station, m.station)
            .is_some_and(|p| p.len() == 2));
    }
}
