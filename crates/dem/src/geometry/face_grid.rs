//! Uniform grid over triangle bounding boxes that fixes the order in which
//! a mesh reports the contacts of one sphere.
//!
//! Every face covers the cells its axis-aligned bounding box overlaps, and a
//! query box covers a range of cells. A face is a candidate of the query when
//! the two ranges overlap; candidates are ordered by the lowest cell of the
//! overlap (cells numbered x fastest, then y, then z), then by face index.
//! The mesh finds its candidates with a [`super::face_bvh::FaceBvh`] and
//! reports their contacts in this order, so the order (and with it every
//! floating-point sum of contact forces) does not depend on how candidates
//! were found.

use nalgebra::Vector3;

/// Cells allowed per face before the cell size is enlarged.
const MAX_CELLS_PER_FACE: usize = 8;

pub(crate) struct FaceGrid {
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    inv_cell: f64,
    dims: [usize; 3],
    /// Lowest and highest cell of each face's box, per axis.
    face_cells: Vec<[[u32; 3]; 2]>,
}

/// The cells a query box covers, lowest and highest per axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct CellRange {
    a: [usize; 3],
    b: [usize; 3],
}

impl FaceGrid {
    /// Builds the grid from per-face bounding boxes `(min, max)`.
    pub(crate) fn build(boxes: &[(Vector3<f64>, Vector3<f64>)]) -> Self {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        let mut mean_size = 0.0;
        for (a, b) in boxes {
            lo = lo.inf(a);
            hi = hi.sup(b);
            mean_size += (b - a).max();
        }
        mean_size /= boxes.len().max(1) as f64;
        let extent = hi - lo;
        let mut cell = mean_size.max(1e-9 * extent.max()).max(f64::MIN_POSITIVE);
        let budget = MAX_CELLS_PER_FACE * boxes.len() + 64;
        let dims_for = |cell: f64| extent.map(|e| (e / cell).floor() as usize + 1);
        let mut dims = dims_for(cell);
        while dims.iter().product::<usize>() > budget {
            cell *= 1.5;
            dims = dims_for(cell);
        }
        let mut grid = Self {
            lo,
            hi,
            inv_cell: 1.0 / cell,
            dims: [dims.x, dims.y, dims.z],
            face_cells: Vec::new(),
        };
        // Cell counts per axis are at most the budget, which fits in u32
        // for any mesh whose face indices do.
        let narrow = |c: [usize; 3]| c.map(|i| i as u32);
        grid.face_cells = boxes
            .iter()
            .map(|(a, b)| [narrow(grid.cell_of(a)), narrow(grid.cell_of(b))])
            .collect();
        grid
    }

    /// Heap memory held by the grid \[B\].
    pub(crate) fn memory_bytes(&self) -> usize {
        std::mem::size_of_val(self.face_cells.as_slice())
    }

    /// The cells the box [`lo`, `hi`] covers; `None` when it misses the
    /// grid's bounds (then no face is a candidate).
    pub(crate) fn query(&self, lo: &Vector3<f64>, hi: &Vector3<f64>) -> Option<CellRange> {
        if (0..3).any(|k| lo[k] > self.hi[k] || hi[k] < self.lo[k]) {
            return None;
        }
        Some(CellRange {
            a: self.cell_of(lo),
            b: self.cell_of(hi),
        })
    }

    /// Rank of `face` among the candidates of `q`: the number of the lowest
    /// cell of the overlap of their ranges (ties broken by face index);
    /// `None` if the face is not a candidate.
    #[inline]
    pub(crate) fn rank(&self, face: u32, q: &CellRange) -> Option<usize> {
        let [first, last] = &self.face_cells[face as usize];
        let mut cell = [0usize; 3];
        for k in 0..3 {
            if first[k] as usize > q.b[k] || (last[k] as usize) < q.a[k] {
                return None;
            }
            cell[k] = (first[k] as usize).max(q.a[k]);
        }
        Some(cell[0] + self.dims[0] * (cell[1] + self.dims[1] * cell[2]))
    }

    /// Calls `f` for the candidates of `q` in rank order, found the slow
    /// way: every cell of the query range in number order and, in each,
    /// every face in index order, a face taken in the first cell of its
    /// range that the walk reaches. The reference the ranks are tested on.
    #[cfg(test)]
    pub(crate) fn walk_candidates(&self, q: &CellRange, mut f: impl FnMut(u32)) {
        for z in q.a[2]..=q.b[2] {
            for y in q.a[1]..=q.b[1] {
                for x in q.a[0]..=q.b[0] {
                    let cell = [x, y, z];
                    for (face, [first, last]) in self.face_cells.iter().enumerate() {
                        let inside = (0..3)
                            .all(|k| first[k] as usize <= cell[k] && cell[k] <= last[k] as usize);
                        let lowest = (0..3).all(|k| (first[k] as usize).max(q.a[k]) == cell[k]);
                        if inside && lowest {
                            f(face as u32);
                        }
                    }
                }
            }
        }
    }

    fn cell_of(&self, p: &Vector3<f64>) -> [usize; 3] {
        let mut c = [0; 3];
        for k in 0..3 {
            let i = ((p[k] - self.lo[k]) * self.inv_cell).floor();
            c[k] = (i.max(0.0) as usize).min(self.dims[k] - 1);
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rank_orders_candidates_like_a_cell_walk() {
        // A 10 × 10 strip of unit boxes plus one box spanning everything.
        let mut boxes: Vec<_> = (0..100)
            .map(|i| {
                let p = Vector3::new(f64::from(i % 10), f64::from(i / 10), 0.0);
                (p, p + Vector3::new(1.0, 1.0, 0.0))
            })
            .collect();
        boxes.push((Vector3::zeros(), Vector3::new(10.0, 10.0, 0.0)));
        let grid = FaceGrid::build(&boxes);
        for (lo, hi) in [
            (Vector3::new(2.5, 3.5, -1.0), Vector3::new(4.2, 5.1, 1.0)),
            (Vector3::new(-3.0, -3.0, -1.0), Vector3::new(0.5, 0.5, 1.0)),
            (Vector3::new(8.9, 0.1, 0.0), Vector3::new(12.0, 9.7, 0.0)),
        ] {
            let q = grid.query(&lo, &hi).unwrap();
            let mut ranked: Vec<(usize, u32)> = (0..boxes.len() as u32)
                .filter_map(|f| grid.rank(f, &q).map(|r| (r, f)))
                .collect();
            ranked.sort_unstable();
            let ranked: Vec<u32> = ranked.into_iter().map(|(_, f)| f).collect();
            let mut walked = Vec::new();
            grid.walk_candidates(&q, |f| walked.push(f));
            assert_eq!(ranked, walked);
            for (f, (a, b)) in boxes.iter().enumerate() {
                if (0..3).all(|k| a[k] <= hi[k] && b[k] >= lo[k]) {
                    assert!(ranked.contains(&(f as u32)), "face {f} missed");
                }
            }
        }
        assert_eq!(
            grid.query(&Vector3::repeat(20.0), &Vector3::repeat(21.0)),
            None
        );
    }
}
