//! Sensing and exploration: a lidar that fills a knowledge grid, and a frontier mission.
//!
//! The exploration mission is the one that makes energy sufficiency hard: the farther the robot
//! gets, the longer (and the less straight) the way home. [`FrontierExplorer`] proposes the
//! nominal velocity `u_nom` only; nothing here knows about batteries — the safety layer filters
//! `u_nom`, and [`super::planner::HomingPlanner`] plans home over the same [`Knowledge`].

use std::cell::RefCell;
use std::rc::Rc;

use super::maze::{walk_cells, Cell, Grid};
use super::passable::PassableCache;
use super::planner::{astar_cells, nearest_passable, path_length, shorten, CostToGo};
use homeward_common::Vec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// What the robot knows about one cell.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CellKnowledge {
    #[default]
    Unknown,
    Free,
    Occupied,
}

/// The robot's map: one [`CellKnowledge`] per cell, over the same geometry as the maze's grid.
#[derive(Debug, Clone)]
pub struct Knowledge {
    pub cols: usize,
    pub rows: usize,
    /// m, side of one cell.
    pub cell: f64,
    /// m, lower-left corner.
    pub origin: Vec2,
    cells: Vec<CellKnowledge>,
    /// The passable grids asked for so far, one per clearance, updated on every change.
    passable: RefCell<Vec<PassableCache>>,
}

/// Clearances whose passable grids a map keeps current.
const MAX_PASSABLE_CACHES: usize = 4;

/// Two maps are equal when they know the same (the passable grids follow from that).
impl PartialEq for Knowledge {
    fn eq(&self, other: &Self) -> bool {
        (self.cols, self.rows, self.cell, self.origin, &self.cells)
            == (
                other.cols,
                other.rows,
                other.cell,
                other.origin,
                &other.cells,
            )
    }
}

impl Knowledge {
    /// Everything unknown, on the geometry of `like`.
    pub fn new(like: &Grid) -> Self {
        Self {
            cols: like.cols,
            rows: like.rows,
            cell: like.cell,
            origin: like.origin,
            cells: vec![CellKnowledge::Unknown; like.cols * like.rows],
            passable: RefCell::new(Vec::new()),
        }
    }

    fn index(&self, c: Cell) -> Option<usize> {
        (c.0 < self.cols && c.1 < self.rows).then(|| c.1 * self.cols + c.0)
    }

    /// The cell holding `p`, if on the grid.
    pub fn cell_of(&self, p: Vec2) -> Option<Cell> {
        let q = (p - self.origin) / self.cell;
        if !(q.x.is_finite() && q.y.is_finite()) || q.x < 0.0 || q.y < 0.0 {
            return None;
        }
        let c = (q.x.floor() as usize, q.y.floor() as usize);
        self.index(c).map(|_| c)
    }

    /// m, centre of cell `c`.
    pub fn centre(&self, c: Cell) -> Vec2 {
        self.origin + Vec2::new(c.0 as f64 + 0.5, c.1 as f64 + 0.5) * self.cell
    }

    /// What is known of `c`; off the grid is known to be impassable.
    pub fn get(&self, c: Cell) -> CellKnowledge {
        self.index(c)
            .map_or(CellKnowledge::Occupied, |i| self.cells[i])
    }

    /// Record `state` for `c`; returns whether `c` was unknown before (a newly observed cell).
    pub fn set(&mut self, c: Cell, state: CellKnowledge) -> bool {
        let Some(i) = self.index(c) else {
            return false;
        };
        let old = self.cells[i];
        let fresh = old == CellKnowledge::Unknown && state != CellKnowledge::Unknown;
        if old != state {
            self.cells[i] = state;
            for cache in self.passable.get_mut().iter_mut() {
                cache.changed(&self.cells, i, old);
            }
        }
        fresh
    }

    pub fn is_free(&self, c: Cell) -> bool {
        self.get(c) == CellKnowledge::Free
    }

    /// Mark every cell whose centre is within `radius` m of `centre` as free: the area the robot
    /// stands in at the start is known (the caller vouches that it is free).
    pub fn mark_free_disc(&mut self, centre: Vec2, radius: f64) {
        let k = (radius / self.cell).ceil() as i64 + 1;
        let q = (centre - self.origin) / self.cell;
        let (cx, cy) = (q.x.floor() as i64, q.y.floor() as i64);
        for y in cy - k..=cy + k {
            for x in cx - k..=cx + k {
                if x < 0 || y < 0 {
                    continue;
                }
                let c = (x as usize, y as usize);
                if self.index(c).is_some() && (self.centre(c) - centre).norm() <= radius {
                    self.set(c, CellKnowledge::Free);
                }
            }
        }
    }

    /// Cells observed so far, free or occupied.
    pub fn observed_cells(&self) -> usize {
        self.cells
            .iter()
            .filter(|&&k| k != CellKnowledge::Unknown)
            .count()
    }

    /// m², the mission's "total area covered": every observed cell, free or occupied (seeing a
    /// wall is as much coverage as seeing floor).
    pub fn area_covered(&self) -> f64 {
        self.observed_cells() as f64 * self.cell * self.cell
    }

    /// The grid planners search: a cell is passable when it is known free and its centre is at
    /// least `clearance` m from every known-occupied cell. Unknown cells are impassable but not
    /// inflated: frontiers, which border the unknown, must stay reachable. The grid is the
    /// map's own, shared (a step reads it without a copy); it is copied only when the map
    /// changes while a caller still holds it.
    pub fn passable_grid(&self, clearance: f64) -> Rc<Grid> {
        let mut caches = self.passable.borrow_mut();
        // Bit-equal clearances share a grid; a few distinct ones are kept.
        let found = caches
            .iter()
            .position(|c| c.clearance().to_bits() == clearance.to_bits());
        let i = found.unwrap_or_else(|| {
            if caches.len() >= MAX_PASSABLE_CACHES {
                caches.remove(0);
            }
            let geometry = Grid::new(self.cols, self.rows, self.cell, self.origin);
            caches.push(PassableCache::build(geometry, &self.cells, clearance));
            caches.len() - 1
        });
        Rc::clone(caches[i].grid())
    }

    /// Whether `c` is known free with an unknown 4-neighbour: where exploring can go on.
    pub fn is_frontier(&self, c: Cell) -> bool {
        if !self.is_free(c) {
            return false;
        }
        let (x, y) = c;
        [
            Some((x + 1, y)),
            Some((x, y + 1)),
            x.checked_sub(1).map(|x| (x, y)),
            y.checked_sub(1).map(|y| (x, y)),
        ]
        .into_iter()
        .flatten()
        .any(|n| self.index(n).is_some() && self.get(n) == CellKnowledge::Unknown)
    }
}

/// A planar lidar: `rays` rays spread evenly over `heading ± fov/2`, each stopped by the first
/// occupied cell or at `range`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Lidar {
    /// m. Default 4.
    pub range: f64,
    /// rad, full field of view. Default 210°.
    pub fov: f64,
    /// Default: enough for ray spacing of half a 0.25 m cell at full range ([`Lidar::rays_for`]).
    pub rays: usize,
}

impl Default for Lidar {
    fn default() -> Self {
        let (range, fov) = (4.0, 210f64.to_radians());
        Self {
            range,
            fov,
            rays: Lidar::rays_for(range, fov, 0.25),
        }
    }
}

impl Lidar {
    /// Rays so that neighbouring rays are at most half a cell apart at `range`: at full range no
    /// cell falls between two rays.
    pub fn rays_for(range: f64, fov: f64, cell: f64) -> usize {
        (fov * range / (0.5 * cell)).ceil().max(0.0) as usize + 1
    }

    /// Cast the rays from `position` over `truth`, recording what they cross in `knowledge`
    /// (same geometry as `truth`); returns how many cells were observed for the first time.
    pub fn scan(
        &self,
        truth: &Grid,
        position: Vec2,
        heading: f64,
        knowledge: &mut Knowledge,
    ) -> usize {
        debug_assert_eq!((truth.cols, truth.rows), (knowledge.cols, knowledge.rows));
        if truth.cell_of(position).is_none() {
            return 0;
        }
        let mut fresh = 0;
        for k in 0..self.rays {
            let a = if self.rays > 1 {
                heading - 0.5 * self.fov + self.fov * k as f64 / (self.rays - 1) as f64
            } else {
                heading
            };
            let end = position + Vec2::new(a.cos(), a.sin()) * self.range;
            walk_cells(
                truth.cols,
                truth.rows,
                truth.cell,
                truth.origin,
                position,
                end,
                false,
                |c| {
                    let hit = truth.is_occupied(c);
                    let state = if hit {
                        CellKnowledge::Occupied
                    } else {
                        CellKnowledge::Free
                    };
                    fresh += usize::from(knowledge.set(c, state));
                    !hit
                },
            );
        }
        fresh
    }
}

/// Settings of the frontier mission.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExplorerConfig {
    /// m/s, nominal speed: the bound on ‖u_nom‖. Default 0.5.
    pub speed: f64,
    /// s, the target and path are chosen afresh at least this often. Default 2.
    pub replan_period: f64,
    /// m, kept from known walls: robot radius plus margin. Default 0.35.
    pub clearance: f64,
    /// m, the next corner becomes the carrot once the robot is this close to the current one
    /// (and sees the next). Default 0.75.
    pub lookahead: f64,
    /// 1/s, speed per metre of path left, so the robot slows onto its target. Default 1.5.
    pub gain: f64,
}

impl Default for ExplorerConfig {
    fn default() -> Self {
        Self {
            speed: 0.5,
            replan_period: 2.0,
            clearance: 0.35,
            lookahead: 0.75,
            gain: 1.5,
        }
    }
}

/// Frontier clusters smaller than this are chased only when nothing bigger is left.
const MIN_CLUSTER: usize = 3;
/// m, candidates within `TIE_M + TIE_FRACTION × best` of the best score count as equal; the
/// seeded draw among them is what makes two seeds explore differently.
const TIE_M: f64 = 1.0;
const TIE_FRACTION: f64 = 0.15;
/// Weight of the distance from the previous target in a frontier's score: it keeps the robot
/// going the way it was going instead of dithering between equal frontiers.
const CONTINUITY: f64 = 0.5;

/// Frontier-based exploration: go to the nearest (by path) frontier cluster, see, repeat.
#[derive(Debug, Clone)]
pub struct FrontierExplorer {
    pub config: ExplorerConfig,
    rng: ChaCha8Rng,
    target: Option<Cell>,
    path: Vec<Vec2>,
    /// Index in `path` of the carrot.
    next: usize,
    /// s, time of the last replan.
    planned_at: f64,
    /// Targets reached that stayed frontiers (their unknown neighbour is not observable).
    given_up: Vec<bool>,
    /// The replans' buffers: the cost-to-go search's, and the cluster walk's marks.
    cost_to_go: CostToGo,
    seen: Vec<bool>,
}

/// Clusters of 8-connected usable frontier cells (reachable, not given up): each as (size,
/// its cheapest cell, that cell's path cost). `seen` is scratch space.
fn frontier_clusters(
    cost: &[f64],
    given_up: &[bool],
    seen: &mut Vec<bool>,
    knowledge: &Knowledge,
    passable: &Grid,
) -> Vec<(usize, Cell, f64)> {
    let cols = knowledge.cols;
    let usable = |c: Cell| {
        let i = c.1 * cols + c.0;
        cost[i].is_finite() && !given_up[i] && knowledge.is_frontier(c)
    };
    seen.clear();
    seen.resize(cost.len(), false);
    let mut clusters: Vec<(usize, Cell, f64)> = Vec::new();
    for i in 0..cost.len() {
        // `usable`, the cheap tests first: most cells are unreachable or inside.
        if seen[i] || !cost[i].is_finite() || given_up[i] {
            continue;
        }
        let c = passable.cell_at(i);
        if !knowledge.is_frontier(c) {
            continue;
        }
        seen[i] = true;
        let mut stack = vec![c];
        let (mut size, mut best) = (0, (c, cost[i]));
        while let Some(f) = stack.pop() {
            size += 1;
            let fc = cost[passable.index(f)];
            if fc < best.1 || (fc == best.1 && passable.index(f) < passable.index(best.0)) {
                best = (f, fc);
            }
            for (m, _) in passable.neighbours8(f) {
                let j = passable.index(m);
                if !seen[j] && usable(m) {
                    seen[j] = true;
                    stack.push(m);
                }
            }
        }
        clusters.push((size, best.0, best.1));
    }
    clusters
}

/// The path from `position` through the A* `cells` (from `start`) to `target`, shortened by
/// line of sight; at least two points.
fn path_along(
    passable: &Grid,
    position: Vec2,
    start: Cell,
    target: Cell,
    cells: &[Cell],
) -> Vec<Vec2> {
    let mut path = Vec::with_capacity(cells.len() + 1);
    path.push(position);
    let skip = usize::from(passable.cell_of(position) == Some(start));
    path.extend(cells.iter().skip(skip).map(|&c| passable.centre(c)));
    if path.len() < 2 {
        path.push(passable.centre(target));
    }
    let mut path = shorten(passable, &path);
    path.dedup();
    if path.len() < 2 {
        path.push(passable.centre(target));
    }
    path
}

impl FrontierExplorer {
    pub fn new(config: ExplorerConfig, seed: u64) -> Self {
        Self {
            config,
            rng: ChaCha8Rng::seed_from_u64(seed),
            target: None,
            path: Vec::new(),
            next: 0,
            planned_at: f64::NEG_INFINITY,
            given_up: Vec::new(),
            cost_to_go: CostToGo::default(),
            seen: Vec::new(),
        }
    }

    /// m, the frontier cell being driven to, if any.
    pub fn target(&self, knowledge: &Knowledge) -> Option<Vec2> {
        self.target.map(|c| knowledge.centre(c))
    }

    /// The current path, robot first (as of the last replan), target last.
    pub fn path(&self) -> &[Vec2] {
        &self.path
    }

    /// The desired velocity `u_nom` at time `now` (s) from `position`, ‖u_nom‖ ≤ `speed`; zero
    /// once no reachable frontier is left.
    pub fn nominal(&mut self, now: f64, position: Vec2, knowledge: &Knowledge) -> Vec2 {
        let n = knowledge.cols * knowledge.rows;
        if self.given_up.len() != n {
            self.given_up = vec![false; n];
        }
        let passable = knowledge.passable_grid(self.config.clearance);
        let reached = self
            .target
            .filter(|&t| (knowledge.centre(t) - position).norm() <= 0.5 * knowledge.cell);
        if let Some(t) = reached {
            if knowledge.is_frontier(t) {
                self.given_up[t.1 * knowledge.cols + t.0] = true;
            }
        }
        let on_passable = passable
            .cell_of(position)
            .is_some_and(|c| !passable.is_occupied(c));
        let due = now - self.planned_at >= self.config.replan_period;
        let stale = match self.target {
            // Nothing left to explore: look again now and then (the map may have grown).
            None => due,
            Some(t) => {
                due || reached.is_some()
                    || !knowledge.is_frontier(t)
                    || self.path.len() < 2
                    || (on_passable && !passable.segment_free(position, self.path[self.next]))
            }
        };
        if stale {
            self.replan(now, position, knowledge, &passable);
        }
        if self.path.len() < 2 {
            return Vec2::zeros();
        }
        self.follow(position, &passable)
    }

    /// Choose a frontier target and plan the path to it over the passable grid.
    fn replan(&mut self, now: f64, position: Vec2, knowledge: &Knowledge, passable: &Grid) {
        self.planned_at = now;
        self.path.clear();
        self.next = 1;
        let previous = self.target.take();
        let Some(start) = nearest_passable(passable, knowledge, position) else {
            return;
        };
        let cost = self.cost_to_go.search(passable, start);
        let cols = knowledge.cols;
        let usable = |c: Cell| {
            let i = c.1 * cols + c.0;
            cost[i].is_finite() && !self.given_up[i] && knowledge.is_frontier(c)
        };
        let mut clusters =
            frontier_clusters(cost, &self.given_up, &mut self.seen, knowledge, passable);
        if clusters.iter().any(|c| c.0 >= MIN_CLUSTER) {
            clusters.retain(|c| c.0 >= MIN_CLUSTER);
        }
        let score = |c: Cell, path_cost: f64| {
            path_cost
                + previous.map_or(0.0, |p| {
                    CONTINUITY * (knowledge.centre(p) - knowledge.centre(c)).norm()
                })
        };
        let mut ranked: Vec<(f64, Cell)> = clusters
            .iter()
            .map(|&(_, c, pc)| (score(c, pc), c))
            .collect();
        ranked.sort_by(|a, b| {
            a.0.total_cmp(&b.0)
                .then(a.1 .1.cmp(&b.1 .1))
                .then(a.1 .0.cmp(&b.1 .0))
        });
        let Some(&(best, _)) = ranked.first() else {
            return;
        };
        let tie = TIE_M + TIE_FRACTION * best;
        let kept =
            previous.filter(|&p| usable(p) && score(p, cost[p.1 * cols + p.0]) <= best + tie);
        let target = match kept {
            Some(p) => p,
            None => {
                let equal = ranked.iter().take_while(|r| r.0 <= best + tie).count();
                ranked[self.rng.gen_range(0..equal)].1
            }
        };
        let Some(cells) = astar_cells(passable, start, target) else {
            self.given_up[target.1 * cols + target.0] = true;
            return;
        };
        self.target = Some(target);
        self.path = path_along(passable, position, start, target, &cells);
    }

    /// Head for the carrot: the current corner of the path, handed on to the next corner once
    /// within `lookahead` and in sight of it, so the robot only ever drives along straight
    /// segments checked free on the passable grid.
    fn follow(&mut self, position: Vec2, passable: &Grid) -> Vec2 {
        let c = &self.config;
        while self.next + 1 < self.path.len()
            && (self.path[self.next] - position).norm() < c.lookahead
            && passable.segment_free(position, self.path[self.next + 1])
        {
            self.next += 1;
        }
        let Some(&carrot) = self.path.get(self.next) else {
            return Vec2::zeros();
        };
        let to = carrot - position;
        let d = to.norm();
        if d < 1e-9 {
            return Vec2::zeros();
        }
        let remaining = d + path_length(&self.path[self.next..]);
        to * ((c.gain * remaining).min(c.speed) / d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maze::{Maze, MazeLayout};

    /// A 10 m square room (0.25 m cells) with a 0.5 m outer wall.
    fn room() -> Grid {
        let mut g = Grid::new(40, 40, 0.25, Vec2::zeros());
        for i in 0..40 {
            for w in [0, 1, 38, 39] {
                g.set((i, w), true);
                g.set((w, i), true);
            }
        }
        g
    }

    fn bearing(from: Vec2, to: Vec2, heading: f64) -> f64 {
        let d = to - from;
        let a = d.y.atan2(d.x) - heading;
        a.sin().atan2(a.cos()).abs()
    }

    #[test]
    fn lidar_sees_within_range_and_fov_only() {
        let g = room();
        let lidar = Lidar::default();
        let mut k = Knowledge::new(&g);
        let (p, heading) = (Vec2::new(5.1, 4.9), 0.3);
        let fresh = lidar.scan(&g, p, heading, &mut k);
        assert_eq!(fresh, k.observed_cells());
        assert!(fresh > 500, "{fresh}");
        let half_diag = 0.25 * std::f64::consts::FRAC_1_SQRT_2;
        for i in 0..40 * 40 {
            let c = g.cell_at(i);
            let q = g.centre(c);
            let (r, b) = ((q - p).norm(), bearing(p, q, heading));
            if k.get(c) != CellKnowledge::Unknown {
                assert!(r <= lidar.range + half_diag, "{c:?} at {r}");
                // A cell is seen when a ray crosses any part of it, up to half a diagonal away.
                let slack = (half_diag / r).min(1.0).asin() + 1e-6;
                assert!(b <= 0.5 * lidar.fov + slack, "{c:?} at bearing {b}");
                assert_eq!(k.get(c) == CellKnowledge::Occupied, g.is_occupied(c));
            } else if r <= lidar.range - 0.25 && b <= 0.5 * lidar.fov - 0.05 {
                panic!("{c:?} in view at {r} m, bearing {b}, not seen");
            }
        }
        assert_eq!(lidar.scan(&g, p, heading, &mut k), 0, "nothing new twice");
    }

    #[test]
    fn lidar_stops_at_walls() {
        let mut g = room();
        for y in 8..32 {
            g.set((26, y), true);
        }
        let lidar = Lidar::default();
        let mut k = Knowledge::new(&g);
        let p = Vec2::new(5.0, 5.0);
        lidar.scan(&g, p, 0.0, &mut k);
        for y in 8..32 {
            assert_eq!(
                k.get((26, y)),
                CellKnowledge::Occupied,
                "wall cell {y} seen"
            );
            for x in 27..38 {
                assert_eq!(k.get((x, y)), CellKnowledge::Unknown, "behind at {x},{y}");
            }
        }
        assert_eq!(k.get((24, 20)), CellKnowledge::Free);
        // Rays off the grid's edge stop there: nothing is recorded off the grid.
        let mut small = Knowledge::new(&g);
        assert!(lidar.scan(&g, Vec2::new(-1.0, 5.0), 0.0, &mut small) == 0);
    }

    /// The definition the kept grid must match: inflate the known walls, block what is not
    /// known free.
    fn passable_from_scratch(k: &Knowledge, clearance: f64) -> Grid {
        let mut walls = Grid::new(k.cols, k.rows, k.cell, k.origin);
        for y in 0..k.rows {
            for x in 0..k.cols {
                if k.get((x, y)) == CellKnowledge::Occupied {
                    walls.set((x, y), true);
                }
            }
        }
        let mut out = walls.inflate(clearance);
        for y in 0..k.rows {
            for x in 0..k.cols {
                if !k.is_free((x, y)) {
                    out.set((x, y), true);
                }
            }
        }
        out
    }

    #[test]
    fn the_kept_passable_grid_matches_a_rebuild_after_every_change() {
        let like = Grid::new(23, 17, 0.25, Vec2::new(-1.0, 2.0));
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for round in 0..40 {
            let mut k = Knowledge::new(&like);
            // Asked for before any change and in the middle: both kinds of cache start.
            let _ = k.passable_grid(0.35);
            for step in 0..400 {
                let c = (rng.gen_range(0..like.cols), rng.gen_range(0..like.rows));
                let state = match rng.gen_range(0..3) {
                    0 => CellKnowledge::Unknown,
                    1 => CellKnowledge::Free,
                    _ => CellKnowledge::Occupied,
                };
                k.set(c, state);
                if step == 150 {
                    let _ = k.passable_grid(0.6);
                }
                if step % 37 == 0 || step == 399 {
                    for clearance in [0.35, 0.6, 0.0] {
                        assert_eq!(
                            *k.passable_grid(clearance),
                            passable_from_scratch(&k, clearance),
                            "round {round}, step {step}, clearance {clearance}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn knowledge_frontiers_and_passable_grid() {
        let g = room();
        let mut k = Knowledge::new(&g);
        k.mark_free_disc(Vec2::new(5.0, 5.0), 1.0);
        assert!((k.area_covered() - k.observed_cells() as f64 * 0.0625).abs() < 1e-12);
        let centre = k.cell_of(Vec2::new(5.0, 5.0)).expect("on the grid");
        assert!(!k.is_frontier(centre));
        assert!(k.is_frontier(k.cell_of(Vec2::new(5.9, 5.1)).expect("on the grid")));
        k.set((20, 23), CellKnowledge::Occupied);
        let p = k.passable_grid(0.35);
        assert!(p.is_occupied((20, 23)) && p.is_occupied((20, 22)) && p.is_occupied((21, 22)));
        assert!(!p.is_occupied((20, 21)), "two cells off is clear of 0.35 m");
        assert!(p.is_occupied((0, 0)), "unknown is impassable");
        assert!(
            !p.is_occupied((23, 20)),
            "known free near unknown stays passable"
        );
    }

    #[test]
    fn explorer_stops_when_everything_is_known() {
        let g = room();
        let mut k = Knowledge::new(&g);
        for i in 0..40 * 40 {
            let c = g.cell_at(i);
            let s = if g.is_occupied(c) {
                CellKnowledge::Occupied
            } else {
                CellKnowledge::Free
            };
            k.set(c, s);
        }
        let mut e = FrontierExplorer::new(ExplorerConfig::default(), 1);
        assert_eq!(e.nominal(0.0, Vec2::new(5.0, 5.0), &k), Vec2::zeros());
        assert!(e.target(&k).is_none());
    }

    struct Run {
        trajectory: Vec<Vec2>,
        initial_area: f64,
        final_area: f64,
    }

    /// Closed loop: a single integrator `x += u dt`, a scan every step, in the corridors maze.
    fn run(seed: u64, horizon: f64) -> Run {
        let m = Maze::generate(MazeLayout::Corridors, 1);
        let lidar = Lidar::default();
        let config = ExplorerConfig::default();
        let mut k = Knowledge::new(&m.grid);
        k.mark_free_disc(m.start, 0.5);
        let (mut x, mut heading, dt) = (m.start, 0.0, 0.1);
        lidar.scan(&m.grid, x, heading, &mut k);
        let initial_area = k.area_covered();
        let mut explorer = FrontierExplorer::new(config, seed);
        let mut trajectory = vec![x];
        for step in 0..(horizon / dt).round() as usize {
            let u = explorer.nominal(step as f64 * dt, x, &k);
            assert!(u.norm() <= config.speed + 1e-12);
            if u.norm() > 1e-9 {
                heading = u.y.atan2(u.x);
            }
            x += u * dt;
            assert!(!m.grid.occupied_at(x), "seed {seed}: into a wall at {x:?}");
            // Driving only along segments through passable cells (centres ≥ 0.375 m from walls)
            // keeps at least 0.375 − half a cell diagonal ≈ 0.2 m (measured: 0.26 m).
            assert!(
                m.grid.clearance(x, 0.5) >= 0.2,
                "seed {seed}: grazing at {x:?}"
            );
            lidar.scan(&m.grid, x, heading, &mut k);
            trajectory.push(x);
        }
        Run {
            trajectory,
            initial_area,
            final_area: k.area_covered(),
        }
    }

    #[test]
    fn explorer_covers_the_corridors_maze() {
        let r = run(1, 600.0);
        eprintln!(
            "area covered: {:.1} m² → {:.1} m²",
            r.initial_area, r.final_area
        );
        // Measured: 23.7 m² → 864.9 m² of the 900 m² world (walls included) in 600 s.
        assert!(r.initial_area < 50.0, "{}", r.initial_area);
        assert!(r.final_area >= 800.0, "{}", r.final_area);
    }

    #[test]
    fn explorer_runs_are_reproducible_and_seeded() {
        let a = run(1, 120.0);
        let b = run(1, 120.0);
        let c = run(2, 120.0);
        assert_eq!(a.trajectory, b.trajectory);
        assert_ne!(a.trajectory, c.trajectory);
    }
}
