//! The operations a distributed world asks of its transport.

/// A group of ranks that exchange bytes. Every collective operation is
/// called by every rank of the group in the same order (as MPI's).
pub trait Comm {
    /// This rank's index, `0..size()`.
    fn rank(&self) -> usize;
    /// Number of ranks.
    fn size(&self) -> usize;
    /// Every rank's `mine`, indexed by rank (collective).
    fn all_gather(&self, mine: &[u8]) -> Vec<Vec<u8>>;
    /// Sends `to[r]` to rank `r` and returns what each rank sent here,
    /// indexed by sender (collective; empty buffers for nothing).
    fn all_to_all(&self, to: Vec<Vec<u8>>) -> Vec<Vec<u8>>;
    /// Element-wise sum of `v` over the ranks, in place (collective).
    fn sum_u32(&self, v: &mut [u32]);
    /// Element-wise sum of `v` over the ranks below this one, in place
    /// (zeros on rank 0; collective).
    fn exclusive_sum_u32(&self, v: &mut [u32]);
    /// Sends `data` to rank `to` (paired with its [`Comm::recv`]).
    fn send(&self, to: usize, data: &[u8]);
    /// Receives what rank `from` sent with [`Comm::send`].
    fn recv(&self, from: usize) -> Vec<u8>;
}
