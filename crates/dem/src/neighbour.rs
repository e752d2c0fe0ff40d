//! Neighbour search: a uniform cell list and a Verlet (skin) pair list.
//!
//! * Cell size h ≥ 2 r_max + skin + cohesive gap, so every pair that can
//!   touch before the next rebuild lies in the 27 surrounding cells.
//! * The list holds each pair once (j > i) within rᵢ + rⱼ + skin + gap, as
//!   CSR rows by i, plus a transposed CSR (pairs where a particle is j) so a
//!   particle can gather its forces in a fixed order.
//! * The list is rebuilt when any particle moved more than skin/2 since the
//!   last build (two particles then closed the gap by at most the skin).
//! * At each rebuild particles are reordered by cell (counting sort, stable)
//!   for memory locality; contact history is carried over by particle id.
//!   Cells are ordered with the axis of the most cells varying slowest, so
//!   neighbouring cells lie at most one slab of the two other axes apart.
//!
//! Cost is O(N) per build; the cell grid is coarsened if the particles are
//! spread so thinly that it would have more than 4N cells.

use crate::world::CHUNK;
use nalgebra::Vector3;
use rayon::prelude::*;

type V3 = Vector3<f64>;

/// Uniform cell grid over the particles' bounding box.
#[derive(Clone, Debug, Default)]
pub struct CellGrid {
    /// Lower corner \[m\].
    pub origin: V3,
    /// Cell edge h \[m\].
    pub h: f64,
    /// Cells per axis.
    pub dims: [usize; 3],
    /// Axes from the fastest to the slowest varying in the cell order. The
    /// slowest has the most cells, so the index distance between
    /// neighbouring cells (how far ahead pass 1 reads, how many chunks wait
    /// for another thread's reactions) is about one slab of the other two.
    /// The fastest is the larger of those two: particles near a floor or
    /// wall then come in long runs, which keeps the body-contact branch
    /// predictable (x fastest, z middle for a wide bed, measured against
    /// z fastest at 1e5 particles).
    pub axes: [usize; 3],
}

impl CellGrid {
    /// A grid covering `pos` with cells of at least `h_min`.
    pub fn covering(pos: &[V3], h_min: f64) -> Self {
        let mut lo = V3::repeat(f64::INFINITY);
        let mut hi = V3::repeat(f64::NEG_INFINITY);
        for p in pos {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        if pos.is_empty() {
            lo = V3::zeros();
            hi = V3::zeros();
        }
        Self::from_bounds(lo, hi, pos.len(), h_min)
    }

    /// The grid [`Self::covering`] makes for `count` particles whose
    /// centres span `lo..=hi` \[m\] (a grid several processes agree on
    /// from their particles' common bounds).
    pub fn from_bounds(lo: V3, hi: V3, count: usize, h_min: f64) -> Self {
        let ext = hi - lo;
        let mut h = h_min.max(1e-12);
        let n = count.max(1) as f64;
        loop {
            let cells: f64 = (0..3).map(|k| (ext[k] / h).floor() + 1.0).product();
            if cells <= 4.0 * n + 27.0 {
                break;
            }
            h *= 1.26;
        }
        let dims = [0, 1, 2].map(|k| ((ext[k] / h).floor() as usize) + 1);
        let mut by_size = [0, 1, 2];
        by_size.sort_by_key(|&k| dims[k]);
        let axes = [by_size[1], by_size[0], by_size[2]];
        CellGrid {
            origin: lo,
            h,
            dims,
            axes,
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// Whether the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Integer cell coordinates of `p`.
    #[inline]
    pub fn coords(&self, p: &V3) -> [usize; 3] {
        [0, 1, 2].map(|k| {
            let c = ((p[k] - self.origin[k]) / self.h).floor();
            (c.max(0.0) as usize).min(self.dims[k] - 1)
        })
    }

    /// Linear cell index of `p`.
    #[inline]
    pub fn index(&self, p: &V3) -> usize {
        self.linear(self.coords(p))
    }

    /// Linear index of the cell with integer coordinates `c`.
    #[inline]
    pub fn linear(&self, c: [usize; 3]) -> usize {
        let [a, b, s] = self.axes;
        (c[s] * self.dims[b] + c[b]) * self.dims[a] + c[a]
    }
}

/// Stable counting sort of particles by cell: fills `order` and
/// `cell_start` so that `order[new] = old` and cell c holds new indices
/// `cell_start[c]..cell_start[c+1]`; `cell_of` is scratch (each particle's
/// cell), reused from call to call.
pub fn sort_by_cell(
    grid: &CellGrid,
    pos: &[V3],
    order: &mut Vec<u32>,
    cell_start: &mut Vec<u32>,
    cell_of: &mut Vec<u32>,
) {
    let ncell = grid.len();
    cell_of.clear();
    pos.par_iter()
        .map(|p| grid.index(p) as u32)
        .collect_into_vec(cell_of);
    cell_start.clear();
    cell_start.resize(ncell + 1, 0);
    for &c in cell_of.iter() {
        cell_start[c as usize + 1] += 1;
    }
    for c in 0..ncell {
        cell_start[c + 1] += cell_start[c];
    }
    order.clear();
    order.resize(pos.len(), 0);
    place_by_offsets(cell_start, cell_of, |slot, i| order[slot] = i as u32);
}

/// The placement of a counting sort without a cursor array: `ptr` holds
/// each bucket's start (len buckets + 1, exclusive prefix sums), `key` each
/// item's bucket; calls `put(slot, item)` in item order, then restores the
/// starts (the cursors end at the next bucket's start, shifted back).
fn place_by_offsets(ptr: &mut [u32], key: &[u32], mut put: impl FnMut(usize, usize)) {
    let buckets = ptr.len() - 1;
    for (i, &b) in key.iter().enumerate() {
        let cursor = &mut ptr[b as usize];
        put(*cursor as usize, i);
        *cursor += 1;
    }
    for b in (1..buckets).rev() {
        ptr[b] = ptr[b - 1];
    }
    if buckets > 0 {
        ptr[0] = 0;
    }
}

/// Half pair list in CSR form plus its transpose.
#[derive(Clone, Debug, Default)]
pub struct PairList {
    /// Row pointers by i (len n+1).
    pub row_ptr: Vec<u32>,
    /// Partner j of each pair (j > i).
    pub partner: Vec<u32>,
    /// Row i of each pair (derived from `row_ptr`, see [`Self::fill_rows`]).
    pub pair_row: Vec<u32>,
    /// Transposed row pointers by j (len n+1).
    pub trans_ptr: Vec<u32>,
    /// Pair indices whose partner is the row's particle, ascending.
    pub trans_pair: Vec<u32>,
    /// Per chunk of [`CHUNK`] particles: the lowest chunk holding the row
    /// of a pair whose partner is in this chunk (the chunk itself if none;
    /// derived, see [`Self::fill_rows`]).
    pub chunk_reach: Vec<u32>,
    /// Partners found per block of [`BUILD_ROWS`] rows (reused buffers).
    pub(crate) scratch: Vec<Vec<u32>>,
}

/// Rows per parallel task of [`PairList::build`].
const BUILD_ROWS: usize = 512;

impl PairList {
    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.partner.len()
    }

    /// Whether the list is empty.
    pub fn is_empty(&self) -> bool {
        self.partner.is_empty()
    }

    /// Builds the list for particles already sorted by cell.
    /// A pair is listed when |xⱼ − xᵢ| < rᵢ + rⱼ + `reach`.
    pub fn build(
        &mut self,
        grid: &CellGrid,
        cell_start: &[u32],
        pos: &[V3],
        radius: &[f64],
        reach: f64,
    ) {
        let n = pos.len();
        let dims = grid.dims;
        let visit = |i: usize, f: &mut dyn FnMut(usize)| {
            let c = grid.coords(&pos[i]);
            let lo = [0, 1, 2].map(|k| c[k].saturating_sub(1));
            let hi = [0, 1, 2].map(|k| (c[k] + 1).min(dims[k] - 1));
            let [fa, fb, fs] = grid.axes;
            let mut cc = [0usize; 3];
            for s in lo[fs]..=hi[fs] {
                cc[fs] = s;
                for b in lo[fb]..=hi[fb] {
                    cc[fb] = b;
                    for a in lo[fa]..=hi[fa] {
                        cc[fa] = a;
                        let cell = grid.linear(cc);
                        let a = cell_start[cell] as usize;
                        let b = cell_start[cell + 1] as usize;
                        for j in a.max(i + 1)..b.max(i + 1) {
                            let d = pos[j] - pos[i];
                            let cut = radius[i] + radius[j] + reach;
                            if d.norm_squared() < cut * cut {
                                f(j);
                            }
                        }
                    }
                }
            }
        };
        // One pass: each block of rows collects its partners in its own
        // buffer and counts them per row, then the buffers are copied into
        // place (the same order as visiting the rows one by one).
        let blocks = n.div_ceil(BUILD_ROWS);
        if self.scratch.len() < blocks {
            self.scratch.resize_with(blocks, Vec::new);
        }
        crate::world::fit(&mut self.row_ptr, n + 1, 0);
        self.scratch[..blocks]
            .par_iter_mut()
            .zip(self.row_ptr[1..].par_chunks_mut(BUILD_ROWS))
            .enumerate()
            .for_each(|(b, (buf, counts))| {
                buf.clear();
                for (l, count) in counts.iter_mut().enumerate() {
                    let before = buf.len();
                    visit(b * BUILD_ROWS + l, &mut |j| buf.push(j as u32));
                    *count = (buf.len() - before) as u32;
                }
            });
        for i in 0..n {
            self.row_ptr[i + 1] += self.row_ptr[i];
        }
        crate::world::fit(&mut self.partner, self.row_ptr[n] as usize, 0);
        let mut rest = &mut self.partner[..];
        let mut places = Vec::with_capacity(blocks);
        for buf in &self.scratch[..blocks] {
            let (here, tail) = rest.split_at_mut(buf.len());
            places.push(here);
            rest = tail;
        }
        places
            .into_par_iter()
            .zip(self.scratch[..blocks].par_iter())
            .for_each(|(dst, src)| dst.copy_from_slice(src));
        self.fill_rows();
        self.fill_transpose();
    }

    /// Recomputes the transpose (`trans_ptr`, `trans_pair`) from the rows.
    pub fn fill_transpose(&mut self) {
        let n = self.row_ptr.len().saturating_sub(1);
        self.trans_ptr.clear();
        self.trans_ptr.resize(n + 1, 0);
        for &j in &self.partner {
            self.trans_ptr[j as usize + 1] += 1;
        }
        for i in 0..n {
            self.trans_ptr[i + 1] += self.trans_ptr[i];
        }
        crate::world::fit(&mut self.trans_pair, self.partner.len(), 0);
        let trans_pair = &mut self.trans_pair;
        place_by_offsets(&mut self.trans_ptr, &self.partner, |slot, k| {
            trans_pair[slot] = k as u32
        });
    }
}

impl PairList {
    /// Recomputes `pair_row` from `row_ptr`, so kernels that take pairs
    /// four at a time across rows read each pair's row instead of walking
    /// the row pointers (a data-dependent branch per row), and
    /// `chunk_reach`, which tells the step which chunks' pair rows must be
    /// done before a chunk's forces are complete.
    pub fn fill_rows(&mut self) {
        crate::world::fit(&mut self.pair_row, self.partner.len(), 0);
        for (i, w) in self.row_ptr.windows(2).enumerate() {
            self.pair_row[w[0] as usize..w[1] as usize].fill(i as u32);
        }
        let n = self.row_ptr.len().saturating_sub(1);
        self.chunk_reach.clear();
        self.chunk_reach
            .extend((0..n.div_ceil(CHUNK).max(1)).map(|c| c as u32));
        for (&i, &j) in self.pair_row.iter().zip(&self.partner) {
            let (ci, cj) = (i as usize / CHUNK, j as usize / CHUNK);
            let r = &mut self.chunk_reach[cj];
            *r = (*r).min(ci as u32);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pair_list_matches_brute_force() {
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let n = 1200;
        let pos0: Vec<V3> = (0..n).map(|_| V3::new(rnd(), rnd(), rnd() * 0.5)).collect();
        let rad: Vec<f64> = (0..n).map(|_| 0.02 + 0.02 * rnd()).collect();
        let reach = 0.01;
        let grid = CellGrid::covering(&pos0, 2.0 * 0.04 + reach);
        let (mut order, mut cs) = (Vec::new(), Vec::new());
        sort_by_cell(&grid, &pos0, &mut order, &mut cs, &mut Vec::new());
        let pos: Vec<V3> = order.iter().map(|&o| pos0[o as usize]).collect();
        let r: Vec<f64> = order.iter().map(|&o| rad[o as usize]).collect();
        let mut pl = PairList::default();
        pl.build(&grid, &cs, &pos, &r, reach);
        let mut brute = 0;
        for i in 0..n {
            for j in i + 1..n {
                let c = r[i] + r[j] + reach;
                if (pos[j] - pos[i]).norm_squared() < c * c {
                    brute += 1;
                    let row = &pl.partner[pl.row_ptr[i] as usize..pl.row_ptr[i + 1] as usize];
                    assert!(row.contains(&(j as u32)));
                }
            }
        }
        assert_eq!(brute, pl.len());
        assert_eq!(pl.trans_pair.len(), pl.len());
        for j in 0..n {
            let t = &pl.trans_pair[pl.trans_ptr[j] as usize..pl.trans_ptr[j + 1] as usize];
            let expect: Vec<u32> = (0..pl.len() as u32)
                .filter(|&k| pl.partner[k as usize] == j as u32)
                .collect();
            assert_eq!(t, &expect[..]);
        }
        for c in 0..grid.len() {
            for new in cs[c]..cs[c + 1] {
                assert_eq!(grid.index(&pos[new as usize]), c);
            }
        }
        assert_eq!(cs[grid.len()] as usize, n);
        for i in 0..n {
            for k in pl.row_ptr[i]..pl.row_ptr[i + 1] {
                assert_eq!(pl.pair_row[k as usize], i as u32);
            }
        }
        let mut reach: Vec<u32> = (0..n.div_ceil(CHUNK) as u32).collect();
        for i in 0..n {
            for k in pl.row_ptr[i]..pl.row_ptr[i + 1] {
                let j = pl.partner[k as usize] as usize;
                reach[j / CHUNK] = reach[j / CHUNK].min((i / CHUNK) as u32);
            }
        }
        assert_eq!(pl.chunk_reach, reach);
        assert!(reach.iter().enumerate().any(|(c, &r)| (r as usize) < c));
    }
}
