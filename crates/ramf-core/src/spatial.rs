//! A uniform-grid spatial index of landmark positions, persistent (clone in O(1), update in
//! O(log n)) so that every particle of a particle filter can own one cheaply.
//!
//! Landmark means move at every update, so the index must support cheap moves; a uniform
//! grid does that in O(log n) where a k-d tree would need rebuilding. Queries return the ids
//! in the cells a disc overlaps, sorted, so results never depend on hashing order.

use imbl::OrdMap;
use nalgebra::Vector2;

type Cell = (i64, i64);

/// Landmark ids bucketed by grid cell.
#[derive(Debug, Clone)]
pub struct Grid {
    cell_size: f64,
    /// Each occupied cell's ids, sorted: a cell holds a few, so a plain vector (copied when
    /// a shared map is written) beats a persistent set in a query's walk.
    cells: OrdMap<Cell, Vec<usize>>,
    /// The cell each id is in, so a move needs only the new position.
    cell_of: OrdMap<usize, Cell>,
}

impl Grid {
    /// An empty grid with square cells of `cell_size` metres (> 0).
    pub fn new(cell_size: f64) -> Self {
        assert!(
            cell_size > 0.0 && cell_size.is_finite(),
            "cell size must be > 0"
        );
        Self {
            cell_size,
            cells: OrdMap::new(),
            cell_of: OrdMap::new(),
        }
    }

    fn cell(&self, p: &Vector2<f64>) -> Cell {
        (
            (p[0] / self.cell_size).floor() as i64,
            (p[1] / self.cell_size).floor() as i64,
        )
    }

    /// Inserts `id` at `p`, or moves it there.
    pub fn insert(&mut self, id: usize, p: &Vector2<f64>) {
        let cell = self.cell(p);
        // Most updates leave a landmark in its cell: touch (and so copy) nothing then.
        if self.cell_of.get(&id) == Some(&cell) {
            return;
        }
        if let Some(old) = self.cell_of.insert(id, cell) {
            self.remove_from_cell(old, id);
        }
        let ids = self.cells.entry(cell).or_default();
        if let Err(at) = ids.binary_search(&id) {
            ids.insert(at, id);
        }
    }

    /// Removes `id` (no-op if absent).
    pub fn remove(&mut self, id: usize) {
        if let Some(cell) = self.cell_of.remove(&id) {
            self.remove_from_cell(cell, id);
        }
    }

    fn remove_from_cell(&mut self, cell: Cell, id: usize) {
        if let Some(ids) = self.cells.get_mut(&cell) {
            ids.retain(|&other| other != id);
            if ids.is_empty() {
                self.cells.remove(&cell);
            }
        }
    }

    /// The ids in every cell the disc of `radius` around `p` overlaps (a superset of the
    /// ids within `radius`), sorted.
    pub fn near(&self, p: &Vector2<f64>, radius: f64) -> Vec<usize> {
        let radius = radius.min(1e12);
        let lo = self.cell(&(p - Vector2::repeat(radius)));
        let hi = self.cell(&(p + Vector2::repeat(radius)));
        let span = (hi.0 - lo.0 + 1) as f64 * (hi.1 - lo.1 + 1) as f64;
        let mut out = Vec::new();
        if span > self.cells.len() as f64 {
            // The disc covers more cells than are occupied: walk the occupied ones (most of
            // the ids are then returned: reserve for all).
            out.reserve(self.len());
            for (c, ids) in self.cells.iter() {
                if (lo.0..=hi.0).contains(&c.0) && (lo.1..=hi.1).contains(&c.1) {
                    out.extend_from_slice(ids);
                }
            }
        } else {
            for i in lo.0..=hi.0 {
                for j in lo.1..=hi.1 {
                    if let Some(ids) = self.cells.get(&(i, j)) {
                        out.extend_from_slice(ids);
                    }
                }
            }
        }
        out.sort_unstable();
        out
    }

    /// Number of ids stored.
    pub fn len(&self) -> usize {
        self.cell_of.len()
    }

    /// Whether the grid is empty.
    pub fn is_empty(&self) -> bool {
        self.cell_of.is_empty()
    }
}
