//! The neighbour list of a world of clumps holds no pair of components of
//! one clump (they overlap by design and move rigidly together).

use super::Clumps;
use crate::neighbour::PairList;

impl Clumps {
    /// Removes from `list` (just built, particle ids `id` by index) every
    /// pair of two components of one clump, keeping the order of the rest,
    /// and recomputes the derived arrays.
    pub(super) fn drop_internal_pairs(&self, list: &mut PairList, id: &[u32]) {
        let n = list.row_ptr.len().saturating_sub(1);
        let clump = |i: u32| self.clump_of_id[id[i as usize] as usize];
        let mut kept = 0usize;
        let mut start = 0usize;
        for i in 0..n {
            let end = list.row_ptr[i + 1] as usize;
            let ci = clump(i as u32);
            for k in start..end {
                let j = list.partner[k];
                if clump(j) != ci {
                    list.partner[kept] = j;
                    kept += 1;
                }
            }
            start = end;
            list.row_ptr[i + 1] = kept as u32;
        }
        list.partner.truncate(kept);
        list.fill_rows();
        list.fill_transpose();
    }
}
