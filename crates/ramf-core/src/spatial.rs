//! A uniform-grid spatial index of landmark positions, persistent (clone in O(1), update in
//! O(log n)) so that every particle of a particle filter can own one cheaply.
//!
//! Landmark means move at every update, so the index must support cheap moves; a uniform
//! grid does that in O(log n) where a k-d tree would need rebuilding. Queries return the ids
//! in the cells a disc overlaps, sorted, so results never depend on hashing order.

use imbl::{OrdMap, OrdSet};
use nalgebra::Vector2;

type Cell = (i64, i64);

/// Landmark ids bucketed by grid cell.
#[derive(Debug, Clone)]
pub struct Grid {
    cell_size: f64,
    cells: OrdMap<Cell, OrdSet<usize>>,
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
        self.cells.entry(cell).or_default().insert(id);
    }

    /// Removes `id` (no-op if absent).
    pub fn remove(&mut self, id: usize) {
        if let Some(cell) = self.cell_of.remove(&id) {
            self.remove_from_cell(cell, id);
        }
    }

    fn remove_from_cell(&mut self, cell: Cell, id: usize) {
        if let Some(set) = self.cells.get_mut(&cell) {
            set.remove(&id);
            if set.is_empty() {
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
        let mut out: Vec<usize> = if span > self.cells.len() as f64 {
            // The disc covers more cells than are occupied: walk the occupied ones.
            self.cells
                .iter()
                .filter(|(c, _)| (lo.0..=hi.0).contains(&c.0) && (lo.1..=hi.1).contains(&c.1))
                .flat_map(|(_, ids)| ids.iter().copied())
                .collect()
        } else {
            (lo.0..=hi.0)
                .flat_map(|i| (lo.1..=hi.1).map(move |j| (i, j)))
                .filter_map(|c| self.cells.get(&c))
                .flat_map(|ids| ids.iter().copied())
                .collect()
        };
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
