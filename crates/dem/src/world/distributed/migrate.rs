//! The neighbour rebuild of a distributed world: one global order for all
//! particles, sorted by cell (stable, so ties keep the previous order)
//! through a histogram of the cells over the ranks, then every particle
//! sent from its owner to each rank that holds it in the new ranges, with
//! its body-contact slots and the history of the active pairs of its row.

use super::{Domain, Ranges, World};
use crate::contact::{ContactHistory, Features, NormalLaw, RollingLaw};
use crate::domain::wire::{Reader, Writer};
use crate::neighbour::CellGrid;
use crate::world::raw::fit;
use crate::world::state::PairStore;
use crate::world::{BodySlot, BODY_SLOTS, NO_REACTION, V3};

/// Appends a body-contact slot.
pub(super) fn put_slot(w: &mut Writer, s: &BodySlot) {
    w.u64(s.key);
    put_history(w, &s.hist);
}

/// Takes a slot [`put_slot`] appended.
pub(super) fn take_slot(r: &mut Reader) -> BodySlot {
    BodySlot {
        key: r.u64(),
        hist: take_history(r),
    }
}

/// Appends a contact history.
pub(super) fn put_history(w: &mut Writer, h: &ContactHistory) {
    w.v3(&h.xi);
    w.v3(&h.roll);
    w.u8(h.bonded as u8);
}

/// Takes a history [`put_history`] appended.
pub(super) fn take_history(r: &mut Reader) -> ContactHistory {
    ContactHistory {
        xi: r.v3(),
        roll: r.v3(),
        bonded: r.u8() != 0,
    }
}

/// The history of pair `k` (what the law keeps of it).
pub(super) fn history(pr: &PairStore, k: usize) -> ContactHistory {
    ContactHistory {
        xi: pr.xi[k],
        roll: pr.roll.get(k).copied().unwrap_or_default(),
        bonded: pr.bonded.get(k).copied().unwrap_or(false),
    }
}

/// One particle as it travels at a rebuild.
struct Arrival {
    /// Position in the new global order.
    index: u64,
    id: u32,
    kin: [V3; 5],
    radius: f64,
    inv_mass: f64,
    inv_inertia: f64,
    slots: [BodySlot; BODY_SLOTS],
    /// Active pairs of its row: partner id and history (with rolling
    /// state, with bonds where the old list kept them).
    row: Vec<(u32, ContactHistory)>,
    kept: (bool, bool),
}

impl World {
    /// Rebuilds the neighbour list of every rank (collective): the rebuild
    /// of a single process (see [`World::rebuild`]) for the particles in
    /// their global order, the grid from the bounds of all of them.
    pub(super) fn distributed_rebuild<F: Features>(&mut self, d: &mut Domain) {
        let t0 = std::time::Instant::now();
        self.pass_stored = None;
        let owned = d.owned_local();
        let ps = &self.particles;
        // Global radius, bounds and count (max and min do not depend on
        // the order they are taken in).
        let mut w = Writer::default();
        let rmax = ps.radius[owned.clone()].iter().cloned().fold(0.0, f64::max);
        let mut lo = V3::repeat(f64::INFINITY);
        let mut hi = V3::repeat(f64::NEG_INFINITY);
        for p in &ps.pos[owned.clone()] {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        w.f64(rmax);
        w.v3(&lo);
        w.v3(&hi);
        let (mut rmax, mut count) = (0.0f64, 0usize);
        let (mut glo, mut ghi) = (V3::repeat(f64::INFINITY), V3::repeat(f64::NEG_INFINITY));
        for (r, b) in d.comm.all_gather(&w.buf).iter().enumerate() {
            let mut rd = Reader::new(b);
            let (m, l, h) = (rd.f64(), rd.v3(), rd.v3());
            if !d.ranges.owned[r].is_empty() {
                rmax = rmax.max(m);
                glo = glo.inf(&l);
                ghi = ghi.sup(&h);
                count += d.ranges.owned[r].len();
            }
        }
        if count == 0 {
            (glo, ghi) = (V3::zeros(), V3::zeros());
        }
        self.rmax = rmax;
        self.skin = if self.config.skin <= 0.0 {
            0.2 * rmax
        } else {
            self.config.skin
        };
        let mut gap = F::Normal::separation_gap(&self.pp_coeffs, 0.5 * rmax);
        for c in &self.body_coeffs {
            gap = gap.max(F::Normal::separation_gap(c, rmax));
        }
        self.reach = self.skin + gap;
        self.body_gaps.clear();
        for c in &self.body_coeffs {
            self.body_gaps.push(F::Normal::separation_gap(c, rmax));
        }
        let grid = CellGrid::from_bounds(glo, ghi, count, 2.0 * rmax + self.reach);
        // New global index of each owned particle: cells before its cell,
        // then the particles of its cell on lower ranks, then those before
        // it here.
        let ncell = grid.len();
        let cells: Vec<u32> = ps.pos[owned.clone()]
            .iter()
            .map(|p| grid.index(p) as u32)
            .collect();
        let mut hist = vec![0u32; ncell];
        for &c in &cells {
            hist[c as usize] += 1;
        }
        let mut below = hist.clone();
        d.comm.exclusive_sum_u32(&mut below);
        let mut total = hist;
        d.comm.sum_u32(&mut total);
        let mut cell_start = vec![0u32; ncell + 1];
        for c in 0..ncell {
            cell_start[c + 1] = cell_start[c] + total[c];
        }
        let ranges = Ranges::new(&grid, &cell_start, d.comm.size());
        let mut to = vec![Writer::default(); d.comm.size()];
        let pr = &self.pairs;
        let rows_valid = pr.list.row_ptr.len() == ps.len() + 1 && pr.on.len() == pr.list.len();
        let kept = (
            pr.roll.len() == pr.list.len() && !pr.list.is_empty(),
            pr.bonded.len() == pr.list.len() && !pr.list.is_empty(),
        );
        for (i, &c) in owned.clone().zip(&cells) {
            let new = cell_start[c as usize] + below[c as usize];
            below[c as usize] += 1;
            let mut w = Writer::default();
            w.u64(new as u64);
            w.u32(ps.id[i]);
            for v in [&ps.pos, &ps.vel, &ps.omega, &ps.force, &ps.torque] {
                w.v3(&v[i]);
            }
            w.f64(ps.radius[i]);
            w.f64(ps.inv_mass[i]);
            w.f64(ps.inv_inertia[i]);
            for s in &ps.body_slots[i] {
                put_slot(&mut w, s);
            }
            w.u8(kept.0 as u8);
            w.u8(kept.1 as u8);
            let row = if rows_valid {
                pr.list.row_ptr[i] as usize..pr.list.row_ptr[i + 1] as usize
            } else {
                0..0
            };
            let active: Vec<usize> = row.filter(|&k| pr.on[k] != 0).collect();
            w.u32(active.len() as u32);
            for k in active {
                w.u32(ps.id[pr.list.partner[k] as usize]);
                put_history(&mut w, &history(pr, k));
            }
            for (r, local) in ranges.local.iter().enumerate() {
                if local.contains(&(new as usize)) {
                    to[r].buf.extend_from_slice(&w.buf);
                }
            }
        }
        let got = d.comm.all_to_all(to.into_iter().map(|w| w.buf).collect());
        let mut arrivals = Vec::new();
        for b in &got {
            let mut r = Reader::new(b);
            while !r.is_done() {
                let index = r.u64();
                let id = r.u32();
                let kin = [r.v3(), r.v3(), r.v3(), r.v3(), r.v3()];
                let (radius, inv_mass, inv_inertia) = (r.f64(), r.f64(), r.f64());
                let slots = std::array::from_fn(|_| take_slot(&mut r));
                let kept = (r.u8() != 0, r.u8() != 0);
                let row = (0..r.u32())
                    .map(|_| (r.u32(), take_history(&mut r)))
                    .collect();
                arrivals.push(Arrival {
                    index,
                    id,
                    kin,
                    radius,
                    inv_mass,
                    inv_inertia,
                    slots,
                    row,
                    kept,
                });
            }
        }
        arrivals.sort_unstable_by_key(|a| a.index);
        let here = ranges.local[d.me()].clone();
        assert_eq!(
            arrivals.len(),
            here.len(),
            "rank {} received {} particles for the {} it holds",
            d.me(),
            arrivals.len(),
            here.len()
        );
        d.ranges = ranges;
        self.place_arrivals::<F>(&arrivals, grid, d);
        self.rebuild_seconds += t0.elapsed().as_secs_f64();
    }

    /// Makes `arrivals` (in the new global order) this rank's particles,
    /// lists their pairs on `grid` and carries the histories they brought.
    fn place_arrivals<F: Features>(
        &mut self,
        arrivals: &[Arrival],
        grid: CellGrid,
        d: &mut Domain,
    ) {
        let ps = &mut self.particles;
        ps.id.clear();
        ps.pos.clear();
        ps.vel.clear();
        ps.omega.clear();
        ps.force.clear();
        ps.torque.clear();
        ps.radius.clear();
        ps.inv_mass.clear();
        ps.inv_inertia.clear();
        ps.body_slots.clear();
        for a in arrivals {
            ps.id.push(a.id);
            ps.pos.push(a.kin[0]);
            ps.vel.push(a.kin[1]);
            ps.omega.push(a.kin[2]);
            ps.force.push(a.kin[3]);
            ps.torque.push(a.kin[4]);
            ps.radius.push(a.radius);
            ps.inv_mass.push(a.inv_mass);
            ps.inv_inertia.push(a.inv_inertia);
            ps.body_slots.push(a.slots);
        }
        ps.pos_at_build.clear();
        ps.pos_at_build.extend_from_slice(&ps.pos);
        let n = ps.len();
        self.idx_of_id.clear();
        self.idx_of_id.resize(self.next_id as usize, u32::MAX);
        for (i, &id) in ps.id.iter().enumerate() {
            self.idx_of_id[id as usize] = i as u32;
        }
        // The held particles are sorted by cell: count them per cell.
        self.cell_start.clear();
        self.cell_start.resize(grid.len() + 1, 0);
        for p in &ps.pos {
            self.cell_start[grid.index(p) + 1] += 1;
        }
        for c in 0..grid.len() {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.grid = grid;
        let pr = &mut self.pairs;
        pr.list.build(
            &self.grid,
            &self.cell_start,
            &ps.pos,
            &ps.radius,
            self.reach,
        );
        let np = pr.list.len();
        let (has_roll, cohesive) = (F::Rolling::HAS_STATE, F::Normal::COHESIVE);
        fit(&mut pr.xi, np, V3::zeros());
        fit(&mut pr.roll, if has_roll { np } else { 0 }, V3::zeros());
        fit(&mut pr.bonded, if cohesive { np } else { 0 }, false);
        fit(&mut pr.fj, np + 2, NO_REACTION);
        fit(&mut pr.tj, np + 2, NO_REACTION);
        fit(&mut pr.on, np, 0);
        let idx = &self.idx_of_id;
        for (ni, a) in arrivals.iter().enumerate() {
            for &(partner, h) in &a.row {
                let nj = idx[partner as usize];
                if nj == u32::MAX {
                    continue;
                }
                let ni = ni as u32;
                let (row, col, sign) = if ni < nj {
                    (ni as usize, nj, 1.0)
                } else {
                    (nj as usize, ni, -1.0)
                };
                let (s, e) = (
                    pr.list.row_ptr[row] as usize,
                    pr.list.row_ptr[row + 1] as usize,
                );
                if let Some(q) = pr.list.partner[s..e].iter().position(|&p| p == col) {
                    let k = s + q;
                    pr.xi[k] = h.xi * sign;
                    if has_roll && a.kept.0 {
                        pr.roll[k] = h.roll * sign;
                    }
                    if cohesive && a.kept.1 {
                        pr.bonded[k] = h.bonded;
                    }
                    pr.on[k] = 1;
                }
            }
        }
        let owned = d.owned_local();
        let mut w = Writer::default();
        w.u64(if owned.is_empty() {
            0
        } else {
            (pr.list.row_ptr[owned.end] - pr.list.row_ptr[owned.start]) as u64
        });
        let ps = &self.particles;
        let uniform = match (ps.radius.first(), ps.inv_mass.first()) {
            (Some(&r), Some(&m))
                if ps.radius.iter().all(|&x| x == r) && ps.inv_mass.iter().all(|&x| x == m) =>
            {
                Some((r, m))
            }
            _ => None,
        };
        w.u8(n.min(1) as u8 + uniform.is_some() as u8);
        let (r0, m0) = uniform.unwrap_or_default();
        w.f64(r0);
        w.f64(m0);
        self.refresh_derived();
        // One process has one radius and mass where every rank that holds
        // particles has the same.
        let mut listed = 0;
        let mut common: Option<Option<(f64, f64)>> = None;
        for b in d.comm.all_gather(&w.buf) {
            let mut r = Reader::new(&b);
            listed += r.u64() as usize;
            let (flag, rr, mm) = (r.u8(), r.f64(), r.f64());
            if flag == 0 {
                continue;
            }
            let this = (flag == 2).then_some((rr, mm));
            common = Some(match common {
                None => this,
                Some(c) if c == this => c,
                Some(_) => None,
            });
        }
        self.uniform = common.flatten();
        d.listed_pairs = listed;
        self.update_body_culling();
        self.needs_rebuild = false;
        self.rebuilds += 1;
        self.rebuild_step = self.steps;
        self.wave.hold = false;
        self.wave.saved_valid = false;
    }
}
