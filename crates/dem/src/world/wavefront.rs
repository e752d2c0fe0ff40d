//! Several steps in one sweep over the chunks (time skewing), so a state
//! too large for the last-level cache comes from memory once per group of
//! steps instead of once per step.
//!
//! Front f of a group runs step n + f: pass 1 and pass 2 of chunk
//! c − f·L, right after front f − 1 has done chunk c − (f − 1)·L, where the
//! lag L is the farthest a pair reaches forward in chunks ([`lag`]). Front
//! f then reads only kinematics front f − 1 has already moved on, and
//! overwrites only reactions front f − 1 has already gathered; each chunk
//! sees the same operations in the same order as in separate steps, so the
//! results are bitwise those of separate steps.
//!
//! What the fronts cannot know in advance is whether a step of the group
//! needs a neighbour rebuild first (a particle that moved more than half
//! the skin) or produced non-finite forces: both are known only once the
//! front before has swept every chunk. So the first front of a group saves
//! the state each chunk had before it (kinematics, pair histories and
//! flags, the body-contact slots it may change; the step's sums and the
//! bodies' wrenches beside), once every [`SAVE_EVERY`] groups of an
//! `advance`; a group that turns out to need a rebuild or to be non-finite
//! puts that state back, and the steps from there run one by one (the same
//! steps, so the same results). A group is tried only where the
//! displacement since the last rebuild, extrapolated linearly, stays under
//! half the skin; a rebuild or a new `advance` drops the saved state.

use super::kernels::{GatherCtx, PairCtx};
use super::{BodySlot, ChunkAcc, StepDiagnostics, BODY_SLOTS, CHUNK, V3};
use crate::body::{BodyState, WrenchAccumulator};
use crate::energy::EnergyLedger;

/// What a step changes besides the arrays of [`Wavefront`], as it was at the
/// saved state.
#[derive(Debug, Default)]
pub(super) struct SavedStep {
    /// Index of the `advance` step the state is before.
    pub(super) k: usize,
    /// Groups run since it was saved.
    pub(super) groups: usize,
    pub(super) time: f64,
    pub(super) steps: u64,
    pub(super) ledger: EnergyLedger,
    pub(super) diag: StepDiagnostics,
    pub(super) guard_last_energy: Option<f64>,
    pub(super) chunk_acc: Vec<ChunkAcc>,
    pub(super) bodies: Vec<(BodyState, WrenchAccumulator)>,
}

/// Smallest state \[B\] ([`super::World::memory_bytes`]) for which an
/// `advance` on one thread runs groups unless told otherwise: about twice
/// a large last-level cache. A state that fits in the cache gains nothing
/// from groups and pays for the saved state (figures: BENCHMARKS.md).
pub(super) const AUTO_MIN_STATE_BYTES: usize = 32 << 20;

/// Steps per group unless told otherwise (figures: BENCHMARKS.md).
pub(super) const AUTO_STEPS: usize = 8;

/// Groups per saved state: saving costs about as much memory traffic as a
/// step (figures: BENCHMARKS.md), a rollback reruns the steps since.
pub(super) const SAVE_EVERY: usize = 4;

/// Farthest a pair reaches forward, in chunks: the largest c − reach\[c\]
/// over the chunks' reaches (`PairList::chunk_reach`).
pub(super) fn lag(reach: &[u32]) -> usize {
    reach
        .iter()
        .enumerate()
        .map(|(c, &r)| c - r as usize)
        .max()
        .unwrap_or(0)
}

/// `v` with `n` elements, refilled with `x` only when its length changes:
/// every group overwrites all of them before reading any.
fn sized<T: Clone>(v: &mut Vec<T>, n: usize, x: T) {
    if v.len() != n {
        super::fit(v, n, x);
    }
}

/// Group settings, the state saved at a group's start and the fronts'
/// per-chunk results.
#[derive(Debug, Default)]
pub(super) struct Wavefront {
    /// Steps per group: `None` picks [`AUTO_STEPS`] for states of at least
    /// [`AUTO_MIN_STATE_BYTES`], else 1 (no groups).
    pub(super) steps: Option<usize>,
    /// No group until the next rebuild (a group was rolled back).
    pub(super) hold: bool,
    /// Tries every eligible group, also where the extrapolated displacement
    /// says it will need a rebuild (tests of the rollback).
    pub(super) try_all: bool,
    /// Groups completed and rolled back.
    pub(super) completed: u64,
    pub(super) rolled_back: u64,
    /// The saved state's steps and sums (buffers reused).
    pub(super) saved: SavedStep,
    /// Whether the saved state is that of the current `advance` and
    /// neighbour list.
    pub(super) saved_valid: bool,
    pub(super) pos: Vec<V3>,
    pub(super) vel: Vec<V3>,
    pub(super) omega: Vec<V3>,
    pub(super) xi: Vec<V3>,
    pub(super) on: Vec<u8>,
    pub(super) roll: Vec<V3>,
    pub(super) bonded: Vec<bool>,
    /// Particles whose body slots pass 2 may change and that have a contact
    /// in them, with their slots (the others' slots are all free).
    pub(super) slots: Vec<(u32, [BodySlot; BODY_SLOTS])>,
    /// Per front, per chunk: the accumulators of its step.
    pub(super) acc: Vec<ChunkAcc>,
    /// Per front, per chunk, per body (at least one): force and torque.
    pub(super) wrench: Vec<[V3; 2]>,
}

impl Wavefront {
    /// Sizes the buffers for `fronts` fronts over `n` particles, `np`
    /// pairs, `nc` chunks and `nb` bodies, those of the saved state only
    /// when it is to be saved (rolling state and bonds where the law has
    /// them).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn prepare(
        &mut self,
        fronts: usize,
        n: usize,
        np: usize,
        nc: usize,
        nb: usize,
        roll: bool,
        bonded: bool,
        save: bool,
    ) {
        let z = V3::zeros();
        if save {
            for v in [&mut self.pos, &mut self.vel, &mut self.omega] {
                sized(v, n, z);
            }
            sized(&mut self.xi, np, z);
            sized(&mut self.on, np, 0);
            sized(&mut self.roll, if roll { np } else { 0 }, z);
            sized(&mut self.bonded, if bonded { np } else { 0 }, false);
            self.slots.clear();
        }
        sized(&mut self.acc, fronts * nc, ChunkAcc::default());
        sized(&mut self.wrench, fronts * nc * nb.max(1), [z; 2]);
    }

    /// Bytes held by the buffers.
    pub(super) fn memory_bytes(&self) -> usize {
        use std::mem::size_of;
        (self.pos.capacity()
            + self.vel.capacity()
            + self.omega.capacity()
            + self.xi.capacity()
            + self.roll.capacity())
            * size_of::<V3>()
            + self.on.capacity()
            + self.bonded.capacity()
            + self.slots.capacity() * size_of::<(u32, [BodySlot; BODY_SLOTS])>()
            + self.acc.capacity() * size_of::<ChunkAcc>()
            + self.wrench.capacity() * size_of::<[V3; 2]>()
            + self.saved.chunk_acc.capacity() * size_of::<ChunkAcc>()
    }

    /// Front `f`'s accumulators and wrenches, `nc` chunks of `nb` bodies.
    pub(super) fn front(&self, f: usize, nc: usize, nb: usize) -> (&[ChunkAcc], &[[V3; 2]]) {
        let w = nc * nb.max(1);
        (
            &self.acc[f * nc..(f + 1) * nc],
            &self.wrench[f * w..(f + 1) * w],
        )
    }

    /// Saves what the group may change of chunk `ch` (before its first
    /// front's pass 1).
    ///
    /// # Safety
    /// Buffers prepared for the arrays of `p` and `g`; no pass of the group
    /// has touched chunk `ch` yet.
    pub(super) unsafe fn save_chunk(&mut self, p: &PairCtx, g: &GatherCtx, ch: usize) {
        use std::ptr::copy_nonoverlapping as copy;
        let (i0, i1) = (ch * CHUNK, ((ch + 1) * CHUNK).min(p.n));
        stream(p.pos.0.add(i0), self.pos.as_mut_ptr().add(i0), i1 - i0);
        stream(p.vel.0.add(i0), self.vel.as_mut_ptr().add(i0), i1 - i0);
        stream(p.omega.0.add(i0), self.omega.as_mut_ptr().add(i0), i1 - i0);
        let (k0, k1) = (p.row_ptr[i0] as usize, p.row_ptr[i1] as usize);
        stream(p.xi.0.add(k0), self.xi.as_mut_ptr().add(k0), k1 - k0);
        copy(p.on.0.add(k0), self.on.as_mut_ptr().add(k0), k1 - k0);
        if !self.roll.is_empty() {
            stream(p.roll.0.add(k0), self.roll.as_mut_ptr().add(k0), k1 - k0);
        }
        if !self.bonded.is_empty() {
            copy(
                p.bonded.0.add(k0),
                self.bonded.as_mut_ptr().add(k0),
                k1 - k0,
            );
        }
        for i in i0..i1 {
            let slots = &*g.slots.at(i);
            let used = slots.iter().any(|s| s.key != u64::MAX);
            if *g.near.get_unchecked(i) & g.cullable != 0 && used {
                self.slots.push((i as u32, *slots));
            }
        }
    }
}

/// Copies `count` vectors from `src` to `dst` with stores that bypass the
/// caches (the saved state is read back only by a rollback, so it should
/// not evict the group's working set, nor be read in before it is
/// written). [`fence`] orders them before the state is read back.
///
/// # Safety
/// As `std::ptr::copy_nonoverlapping`.
#[inline(always)]
unsafe fn stream(src: *const V3, dst: *mut V3, count: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::_mm_stream_si64;
        let (s, d) = (src as *const i64, dst as *mut i64);
        for k in 0..3 * count {
            _mm_stream_si64(d.add(k), *s.add(k));
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    std::ptr::copy_nonoverlapping(src, dst, count);
}

/// Orders the stores of [`stream`] before later loads and stores.
pub(super) fn fence() {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE is part of x86_64.
    unsafe {
        std::arch::x86_64::_mm_sfence()
    };
}
