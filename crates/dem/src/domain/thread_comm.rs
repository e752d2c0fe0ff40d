//! Ranks as threads of one process: the transport of the engine's own
//! tests of a distributed world.

use super::Comm;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Barrier, Mutex};

/// What the threads of one group share: a barrier and one mailbox per
/// (sender, receiver) for the collectives.
struct Shared {
    barrier: Barrier,
    boxes: Mutex<Vec<Vec<u8>>>,
    size: usize,
}

/// One rank of a group of threads (see [`ThreadComm::group`]).
pub struct ThreadComm {
    rank: usize,
    shared: Arc<Shared>,
    to: Vec<Sender<Vec<u8>>>,
    from: Vec<Receiver<Vec<u8>>>,
}

impl ThreadComm {
    /// `size` ranks, one to move into each thread.
    pub fn group(size: usize) -> Vec<ThreadComm> {
        let shared = Arc::new(Shared {
            barrier: Barrier::new(size),
            boxes: Mutex::new(vec![Vec::new(); size * size]),
            size,
        });
        // channels[s][r]: from s to r.
        let mut senders: Vec<Vec<Sender<Vec<u8>>>> = vec![Vec::new(); size];
        let mut receivers: Vec<Vec<Receiver<Vec<u8>>>> = (0..size).map(|_| Vec::new()).collect();
        for s in senders.iter_mut() {
            for r in receivers.iter_mut() {
                let (tx, rx) = channel();
                s.push(tx);
                r.push(rx);
            }
        }
        senders
            .into_iter()
            .zip(receivers)
            .enumerate()
            .map(|(rank, (to, from))| ThreadComm {
                rank,
                shared: shared.clone(),
                to,
                from,
            })
            .collect()
    }

    fn boxes(&self) -> std::sync::MutexGuard<'_, Vec<Vec<u8>>> {
        self.shared.boxes.lock().expect("a rank thread panicked")
    }
}

impl Comm for ThreadComm {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.shared.size
    }

    fn all_gather(&self, mine: &[u8]) -> Vec<Vec<u8>> {
        let n = self.size();
        self.all_to_all(vec![mine.to_vec(); n])
    }

    fn all_to_all(&self, to: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        let n = self.size();
        assert_eq!(to.len(), n, "one buffer per rank");
        {
            let mut b = self.boxes();
            for (r, buf) in to.into_iter().enumerate() {
                b[self.rank * n + r] = buf;
            }
        }
        self.shared.barrier.wait();
        let got = {
            let mut b = self.boxes();
            (0..n)
                .map(|s| std::mem::take(&mut b[s * n + self.rank]))
                .collect()
        };
        self.shared.barrier.wait();
        got
    }

    fn sum_u32(&self, v: &mut [u32]) {
        let all = self.all_gather(&super::wire::u32s(v));
        v.fill(0);
        for b in &all {
            for (x, y) in v.iter_mut().zip(super::wire::read_u32s(b)) {
                *x += y;
            }
        }
    }

    fn exclusive_sum_u32(&self, v: &mut [u32]) {
        let all = self.all_gather(&super::wire::u32s(v));
        v.fill(0);
        for b in &all[..self.rank] {
            for (x, y) in v.iter_mut().zip(super::wire::read_u32s(b)) {
                *x += y;
            }
        }
    }

    fn send(&self, to: usize, data: &[u8]) {
        self.to[to]
            .send(data.to_vec())
            .expect("the receiving rank thread is gone");
    }

    fn recv(&self, from: usize) -> Vec<u8> {
        self.from[from]
            .recv()
            .expect("the sending rank thread is gone")
    }
}
