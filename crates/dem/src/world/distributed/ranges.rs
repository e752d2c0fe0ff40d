//! Which particles each rank owns and holds: contiguous ranges of the
//! global particle order, owned ones cut at chunk boundaries.

use super::super::CHUNK;
use crate::neighbour::CellGrid;
use std::ops::Range;

/// Per rank, the global indices (positions in the order of the same world
/// on one process) it owns and those it holds (owned plus ghosts).
#[derive(Clone, Debug)]
pub(super) struct Ranges {
    /// Owned: whole chunks, rank r the chunks r·C/R..(r+1)·C/R of C.
    pub(super) owned: Vec<Range<usize>>,
    /// Held: the owned ones and every particle of the cells next to an
    /// owned particle's cell, widened down to a chunk boundary.
    pub(super) local: Vec<Range<usize>>,
}

impl Ranges {
    /// The owned ranges of `n` particles over `size` ranks.
    fn owned(n: usize, size: usize) -> Vec<Range<usize>> {
        let nc = n.div_ceil(CHUNK);
        (0..size)
            .map(|r| (r * nc / size * CHUNK).min(n)..((r + 1) * nc / size * CHUNK).min(n))
            .collect()
    }

    /// Before the first rebuild: every rank holds all `n` particles.
    pub(super) fn everything(n: usize, size: usize) -> Self {
        Ranges {
            owned: Self::owned(n, size),
            local: vec![0..n; size],
        }
    }

    /// The ranges for particles sorted by the cells of `grid`, cell c
    /// holding global indices `cell_start[c]..cell_start[c + 1]`.
    pub(super) fn new(grid: &CellGrid, cell_start: &[u32], size: usize) -> Self {
        let n = *cell_start.last().expect("one start per cell and the end") as usize;
        let owned = Self::owned(n, size);
        let ncell = cell_start.len() - 1;
        let cell_of = |g: usize| cell_start.partition_point(|&s| s as usize <= g) - 1;
        let [a, b, _] = grid.axes;
        // Farthest apart two neighbouring cells lie in the cell order.
        let span = grid.dims[a] * grid.dims[b] + grid.dims[a] + 1;
        let local = owned
            .iter()
            .map(|o| {
                if o.is_empty() {
                    return o.clone();
                }
                let first = cell_of(o.start).saturating_sub(span);
                let last = (cell_of(o.end - 1) + span + 1).min(ncell);
                let start = cell_start[first] as usize / CHUNK * CHUNK;
                start.min(o.start)..(cell_start[last] as usize).max(o.end)
            })
            .collect();
        Ranges { owned, local }
    }
}
