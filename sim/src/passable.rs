//! The planners' passable grid, kept current as the map grows.
//!
//! A cell is passable when it is known free, its centre is at least the clearance from the
//! grid's edge, and no known-occupied cell's clearance disc covers it ([`Grid::inflate`]).
//! Rebuilding that from the whole map took most of a maze run's time, at every control step;
//! here each map change updates the cells it touches: a count per cell of the occupied cells
//! covering it, raised or lowered as a cell becomes or stops being occupied.

use std::rc::Rc;

use super::explore::CellKnowledge;
use super::maze::Grid;

/// One clearance's passable grid over a map.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PassableCache {
    clearance: f64,
    offsets: Vec<(i64, i64)>,
    near_edge: Vec<bool>,
    /// Known-occupied cells whose clearance disc covers each cell.
    covered: Vec<u32>,
    /// Occupied = not passable. Shared with the planners that asked for it (a control step
    /// reads it, it is not copied); a change while one still holds it copies it first.
    grid: Rc<Grid>,
}

impl PassableCache {
    /// The passable grid of `cells` (row-major over the cells of `geometry`, an empty grid of
    /// the map's shape) at `clearance` m.
    pub(crate) fn build(geometry: Grid, cells: &[CellKnowledge], clearance: f64) -> Self {
        let n = cells.len();
        let inflating = clearance > 0.0;
        let offsets = if inflating {
            geometry.inflation_offsets(clearance)
        } else {
            Vec::new()
        };
        let near_edge = (0..n)
            .map(|i| inflating && geometry.near_edge(i, clearance))
            .collect();
        let mut cache = Self {
            clearance,
            offsets,
            near_edge,
            covered: vec![0; n],
            grid: Rc::new(geometry),
        };
        for (i, &k) in cells.iter().enumerate() {
            if k == CellKnowledge::Occupied {
                cache.cover(i, 1);
            }
        }
        for i in 0..n {
            cache.refresh(cells, i);
        }
        cache
    }

    pub(crate) fn clearance(&self) -> f64 {
        self.clearance
    }

    pub(crate) fn grid(&self) -> &Rc<Grid> {
        &self.grid
    }

    /// Cell `i` of `cells` changed from `old` to its value now.
    pub(crate) fn changed(&mut self, cells: &[CellKnowledge], i: usize, old: CellKnowledge) {
        let new = cells[i];
        if old == CellKnowledge::Occupied && new != CellKnowledge::Occupied {
            self.cover(i, -1);
            self.refresh_covered(cells, i);
        } else if new == CellKnowledge::Occupied && old != CellKnowledge::Occupied {
            self.cover(i, 1);
            self.refresh_covered(cells, i);
        }
        self.refresh(cells, i);
    }

    fn cover(&mut self, i: usize, by: i32) {
        for j in self.grid.covered_by(i, &self.offsets) {
            self.covered[j] = self.covered[j].saturating_add_signed(by);
        }
    }

    fn refresh_covered(&mut self, cells: &[CellKnowledge], i: usize) {
        let offsets = std::mem::take(&mut self.offsets);
        let covered: Vec<usize> = self.grid.covered_by(i, &offsets).collect();
        self.offsets = offsets;
        for j in covered {
            self.refresh(cells, j);
        }
    }

    fn refresh(&mut self, cells: &[CellKnowledge], i: usize) {
        let passable =
            cells[i] == CellKnowledge::Free && !self.near_edge[i] && self.covered[i] == 0;
        let c = self.grid.cell_at(i);
        if self.grid.is_occupied(c) == passable {
            Rc::make_mut(&mut self.grid).set(c, !passable);
        }
    }
}
