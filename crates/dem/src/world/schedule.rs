//! Order of a step's two passes over the chunks: each chunk's pair rows
//! (pass 1) and, as soon as its forces are complete, its gather (pass 2,
//! which may also kick and drift it), so a chunk's data is still in cache
//! for its second pass.
//!
//! A pair (i, j) has j > i, so the reactions a chunk gathers come from its
//! own rows and those of earlier chunks, back to its reach
//! (`PairList::chunk_reach`). Its gather may run once pass 1 has done every
//! chunk from its reach to itself, and must run before none of them is
//! left to do (pass 1 of those reads its positions and velocities, which
//! the gather's drift updates). In chunk order both hold with each chunk's
//! pass 1 followed at once by its gather.
//!
//! On T threads the chunks are cut into T contiguous segments, each run in
//! chunk order by one task. The first cut is by estimated work; after each
//! step a boundary moves by one chunk towards the segment that took less
//! time when the two differ by more than a chunk's average time (work per
//! chunk varies with depth and with the walls a chunk touches). A chunk whose reach
//! lies before its segment's start is *deferred*: its gather waits for the
//! previous segment's pass 1 and its own segment's pass 1 up to its last
//! deferred chunk. Each side counts on the boundary's signal when it has
//! done its part; the second to arrive gathers the deferred chunks (as a
//! rule the previous segment's task, which has them in cache). Nobody
//! waits, so a pool that runs both tasks on one thread cannot deadlock.
//! Where a quarter or more of the chunks would wait (a few chunks per
//! thread) or no cut exists, pass 1 runs on every chunk and then every
//! gather, each spread over the threads (two joins per step).
//! Each chunk's passes are the same operations whatever the cut, so
//! results do not depend on the number of threads.

use rayon::prelude::*;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::time::Instant;

/// Relative cost of a particle's gather, kick and drift against one listed
/// pair in pass 1, for the first cut only (a rough guess: the cut then
/// follows the measured times).
const PARTICLE_COST: usize = 3;

/// A cut of the chunks into segments, reused from step to step.
#[derive(Debug, Default)]
pub(super) struct Schedule {
    /// First chunk of each segment, then the chunk count.
    start: Vec<usize>,
    /// Per segment: its last deferred chunk + 1 (its start when none).
    deferred_end: Vec<usize>,
    /// Deferred chunks in all segments.
    waiting: usize,
    /// Per segment boundary: how many sides have done their part.
    signal: Vec<AtomicU32>,
    /// Per segment: time its task took in the last run \[ns\].
    busy_ns: Vec<AtomicU64>,
    /// (chunks, threads) the cut was made for.
    cut_for: (usize, usize),
    /// Run pass 1 on every chunk, then every gather, each in parallel: on
    /// several threads where no cut exists or a quarter or more of the
    /// chunks would wait for another segment (a few chunks per thread).
    two_phase: bool,
}

impl Schedule {
    /// Cuts `reach.len()` chunks into up to `threads` segments of about
    /// equal work, listed pairs per chunk from `row_ptr` (chunks of `chunk`
    /// rows). Falls back to fewer segments where a deferred chunk would
    /// reach past the previous segment.
    pub(super) fn plan(&mut self, reach: &[u32], row_ptr: &[u32], chunk: usize, threads: usize) {
        self.cut(reach, row_ptr, chunk, threads);
        let segments = self.start.len() - 1;
        self.two_phase = threads > 1 && (segments == 1 || 4 * self.waiting >= reach.len());
    }

    /// The cut of [`Self::plan`].
    fn cut(&mut self, reach: &[u32], row_ptr: &[u32], chunk: usize, threads: usize) {
        let nc = reach.len();
        if self.cut_for == (nc, threads) && self.start.len() > 2 {
            if self.rebalance(reach) {
                return;
            }
        } else if self.cut_for == (nc, threads) && self.fill_deferred(reach) {
            return;
        }
        self.cut_for = (nc, threads);
        let n = row_ptr.len() - 1;
        let cost = |c: usize| {
            let (a, b) = (c * chunk, ((c + 1) * chunk).min(n));
            (row_ptr[b] - row_ptr[a]) as usize + PARTICLE_COST * (b - a)
        };
        let total: usize = (0..nc).map(cost).sum();
        let mut segments = threads.clamp(1, nc.max(1));
        loop {
            self.start.clear();
            self.start.push(0);
            let mut done = 0usize;
            for c in 0..nc {
                let t = self.start.len();
                if t < segments && done * segments >= t * total {
                    self.start.push(c);
                }
                done += cost(c);
            }
            self.start.push(nc);
            // One segment never fails; its deferred chunks are none.
            if self.fill_deferred(reach) {
                break;
            }
            segments -= 1;
        }
        self.signal
            .resize_with(self.start.len() - 1, Default::default);
        self.busy_ns
            .resize_with(self.start.len() - 1, Default::default);
        for b in &self.busy_ns {
            b.store(0, Ordering::Relaxed);
        }
    }

    /// Moves each boundary by one chunk towards the segment that took
    /// less time in the last run, where the two differ by more than a
    /// chunk's average time; false (cut unchanged) if the result is not
    /// valid for `reach`.
    fn rebalance(&mut self, reach: &[u32]) -> bool {
        let nc = reach.len();
        let busy: u64 = self.busy_ns.iter().map(|b| b.load(Ordering::Relaxed)).sum();
        let per_chunk = busy / nc.max(1) as u64;
        for t in 1..self.start.len() - 1 {
            let a = self.busy_ns[t - 1].load(Ordering::Relaxed);
            let b = self.busy_ns[t].load(Ordering::Relaxed);
            if a > b + per_chunk && self.start[t] > self.start[t - 1] + 1 {
                self.start[t] -= 1;
                if !self.fill_deferred(reach) {
                    self.start[t] += 1;
                }
            } else if b > a + per_chunk && self.start[t] + 1 < self.start[t + 1] {
                self.start[t] += 1;
                if !self.fill_deferred(reach) {
                    self.start[t] -= 1;
                }
            }
        }
        self.fill_deferred(reach)
    }

    /// Finds each segment's deferred chunks; false when one reaches past
    /// the previous segment.
    fn fill_deferred(&mut self, reach: &[u32]) -> bool {
        self.deferred_end.clear();
        self.waiting = 0;
        for t in 0..self.start.len() - 1 {
            let (s, e) = (self.start[t], self.start[t + 1]);
            let mut end = s;
            for (c, &r) in reach.iter().enumerate().take(e).skip(s) {
                let r = r as usize;
                if r < s {
                    if t == 0 || r < self.start[t - 1] {
                        return false;
                    }
                    end = c + 1;
                    self.waiting += 1;
                }
            }
            self.deferred_end.push(end);
        }
        true
    }

    /// Runs `pass1` and then `gather` on every chunk, each gather after
    /// the pass 1 of every chunk from its reach to itself and before pass 1
    /// of any chunk that reads it (see the module documentation).
    pub(super) fn run(
        &self,
        reach: &[u32],
        pass1: &(impl Fn(usize) + Sync),
        gather: &(impl Fn(usize) + Sync),
    ) {
        let segments = self.start.len() - 1;
        if self.two_phase {
            for b in &self.busy_ns {
                b.store(0, Ordering::Relaxed);
            }
            (0..reach.len()).into_par_iter().for_each(pass1);
            (0..reach.len()).into_par_iter().for_each(gather);
            return;
        }
        if segments == 1 {
            for c in 0..self.start[1] {
                pass1(c);
                gather(c);
            }
            return;
        }
        for s in &self.signal {
            s.store(0, Ordering::Relaxed);
        }
        let deferred = |t: usize, c: usize| (reach[c] as usize) < self.start[t];
        // Arrives at boundary t; the second side to arrive gathers its
        // deferred chunks (AcqRel: it sees the first side's pass 1).
        let arrive = |t: usize| {
            if self.signal[t].fetch_add(1, Ordering::AcqRel) == 1 {
                for c in self.start[t]..self.deferred_end[t] {
                    if deferred(t, c) {
                        gather(c);
                    }
                }
            }
        };
        (0..segments).into_par_iter().for_each(|t| {
            let t0 = Instant::now();
            let (s, e) = (self.start[t], self.start[t + 1]);
            let last_deferred = self.deferred_end[t].checked_sub(1).filter(|&d| d >= s);
            if last_deferred.is_none() && t > 0 {
                arrive(t);
            }
            for c in s..e {
                pass1(c);
                if !deferred(t, c) {
                    gather(c);
                }
                if Some(c) == last_deferred {
                    arrive(t);
                }
            }
            if t + 1 < segments {
                arrive(t + 1);
            }
            self.busy_ns[t].store(t0.elapsed().as_nanos() as u64, Ordering::Relaxed);
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU64;

    /// Every chunk gets one pass 1 and one gather, each gather after the
    /// pass 1 of every chunk from its reach to itself, on 1 to 5 threads,
    /// with reaches of 0 to 6 chunks back (also past whole segments, which
    /// forces fewer segments) and cuts that move from run to run.
    #[test]
    fn gathers_follow_the_pass_1_of_every_chunk_they_depend_on() {
        let mut seed = 7u64;
        let mut rnd = |m: u64| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) % m
        };
        for case in 0..12 {
            let nc = 1 + rnd(40) as usize;
            let back = (case % 4) as u64 * 2;
            let reach: Vec<u32> = (0..nc)
                .map(|c| c.saturating_sub(rnd(back + 1) as usize) as u32)
                .collect();
            let mut row_ptr = vec![0u32];
            for _ in 0..nc * 4 {
                let last = *row_ptr.last().unwrap();
                row_ptr.push(last + rnd(8) as u32);
            }
            for threads in 1..=5 {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let mut s = Schedule::default();
                for _ in 0..5 {
                    let clock = AtomicU64::new(1);
                    let p1: Vec<AtomicU64> = (0..nc).map(|_| AtomicU64::new(0)).collect();
                    let ga: Vec<AtomicU64> = (0..nc).map(|_| AtomicU64::new(0)).collect();
                    let tick = |v: &AtomicU64| {
                        let t = clock.fetch_add(1, Ordering::SeqCst);
                        assert_eq!(v.swap(t, Ordering::SeqCst), 0, "a pass ran twice");
                    };
                    pool.install(|| {
                        s.plan(&reach, &row_ptr, 4, rayon::current_num_threads());
                        s.run(&reach, &|c| tick(&p1[c]), &|c| tick(&ga[c]));
                    });
                    // A deferred chunk reaches no further back than the
                    // segment before its own (which the order alone does
                    // not show: a race would have to be lost).
                    for t in 1..s.start.len() - 1 {
                        for &r in &reach[s.start[t]..s.start[t + 1]] {
                            assert!(r as usize >= s.start[t - 1], "reach past a segment");
                        }
                    }
                    for c in 0..nc {
                        let g = ga[c].load(Ordering::SeqCst);
                        assert!(g > 0, "chunk {c} not gathered");
                        for (d, p) in p1.iter().enumerate().take(c + 1).skip(reach[c] as usize) {
                            let p = p.load(Ordering::SeqCst);
                            assert!(p > 0 && p < g, "gather {c} before pass 1 of {d}");
                        }
                    }
                    // Uneven times, so the cut moves.
                    for b in &s.busy_ns {
                        b.store(rnd(1000), Ordering::Relaxed);
                    }
                }
            }
        }
    }
}
