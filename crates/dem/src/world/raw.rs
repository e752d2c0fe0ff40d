//! What the parallel passes share: the chunk size that cuts the work and
//! fixes the order of every sum, raw pointers into arrays written by
//! disjoint chunks, and buffer refilling that keeps allocations.

/// Particles per chunk of parallel work and of every reduction. The
/// threads' segments are cut at chunk boundaries, so smaller chunks balance
/// them better (256 was measured against 512 on 2 threads at 1e4, see
/// BENCHMARKS.md); the chunk size sets the order of the sums, so a change
/// moves results by rounding.
pub const CHUNK: usize = 256;

/// The start of an array that the tasks of one parallel pass share, taken
/// from a `&mut` borrow of it and used while the array is neither moved nor
/// resized. Each task writes only the indices its chunk owns (its
/// particles, the pairs of its rows, its accumulators and body-wrench
/// slots; at a rebuild, the one new pair an old pair maps to) and reads
/// other indices only where no task writes them meanwhile (pass 1 reads the
/// kinematics of chunks whose pass 2 the schedule has not run yet).
#[derive(Clone, Copy)]
pub(super) struct Ptr<T>(pub(super) *mut T);
// SAFETY: a `Ptr` gives access to its elements only through the unsafe
// `at` and `get`, whose callers keep the invariant above: no index is
// accessed by two threads while one of them writes it. Sending it to
// another thread therefore shares no element without synchronisation;
// `T: Send` because that thread then writes (moves into) elements.
unsafe impl<T: Send> Send for Ptr<T> {}
// SAFETY: the rayon tasks of a pass share `&Ptr`; by the same invariant,
// each writes only the indices its chunk owns, so a shared `Ptr` hands out
// no aliasing `&mut T`; `T: Send` as for `Send`.
unsafe impl<T: Send> Sync for Ptr<T> {}
impl<T> Ptr<T> {
    /// # Safety
    /// `i` is in bounds; callers write disjoint indices from different
    /// threads.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub(super) unsafe fn at(&self, i: usize) -> &mut T {
        &mut *self.0.add(i)
    }
    /// # Safety
    /// `i` is in bounds and no thread writes index `i` meanwhile.
    #[inline(always)]
    pub(super) unsafe fn get(&self, i: usize) -> T
    where
        T: Copy,
    {
        *self.0.add(i)
    }
}

/// Clears `v` and fills it with `n` copies of `x`, growing the allocation
/// (by an eighth more than needed) only when it is too small, and trimming
/// it when it is far too large, so capacity tracks the pair count.
pub(crate) fn fit<T: Clone>(v: &mut Vec<T>, n: usize, x: T) {
    v.clear();
    if v.capacity() < n {
        v.reserve_exact(n + n / 8);
    } else if v.capacity() > 2 * n + 1024 {
        v.shrink_to(n + n / 8);
    }
    v.resize(n, x);
}
