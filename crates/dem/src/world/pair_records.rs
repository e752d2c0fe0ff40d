//! Pair histories keyed by particle ids, independent of the index order
//! (snapshots, restarts).

use super::World;
use crate::contact::ContactHistory;

/// Pair history record keyed by particle ids (snapshots, restarts).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairRecord {
    /// Id of the particle the history is relative to.
    pub id_i: u32,
    /// Id of the partner.
    pub id_j: u32,
    /// History.
    pub hist: ContactHistory,
}

impl World {
    /// Pair histories keyed by ids (non-zero ones only). Reads only.
    pub fn pair_records(&self) -> Vec<PairRecord> {
        let pr = &self.pairs;
        let mut out = Vec::new();
        for i in 0..self
            .particles
            .len()
            .min(pr.list.row_ptr.len().saturating_sub(1))
        {
            for k in pr.list.row_ptr[i] as usize..pr.list.row_ptr[i + 1] as usize {
                let hist = ContactHistory {
                    xi: pr.xi[k],
                    roll: pr.roll.get(k).copied().unwrap_or_default(),
                    bonded: pr.bonded.get(k).copied().unwrap_or(false),
                };
                if hist != ContactHistory::default() {
                    out.push(PairRecord {
                        id_i: self.particles.id[i],
                        id_j: self.particles.id[pr.list.partner[k] as usize],
                        hist,
                    });
                }
            }
        }
        out
    }

    /// Restores pair histories from records (after the particles were added).
    pub fn restore_pair_records(&mut self, records: &[PairRecord]) {
        self.pass_stored = None;
        self.rebuild();
        let mut sorted: Vec<(u64, ContactHistory)> = records
            .iter()
            .flat_map(|r| {
                let neg = ContactHistory {
                    xi: -r.hist.xi,
                    roll: -r.hist.roll,
                    bonded: r.hist.bonded,
                };
                [
                    (((r.id_i as u64) << 32) | r.id_j as u64, r.hist),
                    (((r.id_j as u64) << 32) | r.id_i as u64, neg),
                ]
            })
            .collect();
        sorted.sort_by_key(|e| e.0);
        let pr = &mut self.pairs;
        for i in 0..self.particles.len() {
            for k in pr.list.row_ptr[i] as usize..pr.list.row_ptr[i + 1] as usize {
                let key = ((self.particles.id[i] as u64) << 32)
                    | self.particles.id[pr.list.partner[k] as usize] as u64;
                if let Ok(p) = sorted.binary_search_by_key(&key, |e| e.0) {
                    let h = sorted[p].1;
                    pr.on[k] = 1;
                    pr.xi[k] = h.xi;
                    if !pr.roll.is_empty() {
                        pr.roll[k] = h.roll;
                    }
                    if !pr.bonded.is_empty() {
                        pr.bonded[k] = h.bonded;
                    }
                }
            }
        }
        self.forces_valid = false;
    }
}
