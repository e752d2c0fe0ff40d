//! The neighbour rebuild: particles reordered by cell, the Verlet list
//! rebuilt, the history of active pairs carried over by ids.

use super::raw::{fit, Ptr};
use super::{World, NO_REACTION, V3};
use crate::contact::{Features, NormalLaw, RollingLaw};
use crate::neighbour::{sort_by_cell, CellGrid};
use rayon::prelude::*;

impl World {
    /// Largest gap \[m\] at which a particle–particle or particle–body
    /// contact of the law `F::Normal` still acts (0 without cohesion).
    fn max_gap<F: Features>(&self) -> f64 {
        let rmax = self.particles.radius.iter().cloned().fold(0.0, f64::max);
        let mut m = F::Normal::separation_gap(&self.pp_coeffs, 0.5 * rmax);
        for c in &self.body_coeffs {
            m = m.max(F::Normal::separation_gap(c, rmax));
        }
        m
    }

    /// Rebuilds the neighbour list now (reorders particles by cell).
    pub fn rebuild(&mut self) {
        self.pass_stored = None;
        dispatch!(self, rebuild_with_order(None));
    }

    /// Rebuilds the neighbour list, first keeping only the particles at the
    /// indices `subset` where given; the laws `F` tell how far contacts
    /// reach and which pair history they keep.
    pub(super) fn rebuild_with_order<F: Features>(&mut self, subset: Option<&[u32]>) {
        let t0 = std::time::Instant::now();
        let rmax = self.particles.radius.iter().cloned().fold(0.0, f64::max);
        self.rmax = rmax;
        if self.config.skin <= 0.0 {
            self.skin = 0.2 * rmax;
        } else {
            self.skin = self.config.skin;
        }
        self.reach = self.skin + self.max_gap::<F>();
        self.body_gaps.clear();
        for c in &self.body_coeffs {
            self.body_gaps.push(F::Normal::separation_gap(c, rmax));
        }
        // Old pair data (double buffered, so no allocation in steady state),
        // keyed by ids through the old index → id map.
        std::mem::swap(&mut self.pairs, &mut self.spare_pairs);
        {
            // Only rows, partners and history of the old list are needed;
            // the buffers for the transpose, pair rows, list building and
            // reactions stay single.
            let (cur, old) = (&mut self.pairs, &mut self.spare_pairs);
            std::mem::swap(&mut cur.fj, &mut old.fj);
            std::mem::swap(&mut cur.tj, &mut old.tj);
            std::mem::swap(&mut cur.list.trans_ptr, &mut old.list.trans_ptr);
            std::mem::swap(&mut cur.list.trans_pair, &mut old.list.trans_pair);
            std::mem::swap(&mut cur.list.pair_row, &mut old.list.pair_row);
            std::mem::swap(&mut cur.list.scratch, &mut old.list.scratch);
        }
        let n_old = self.particles.len();
        let old_valid = self.spare_pairs.list.row_ptr.len() == n_old + 1
            && self.spare_pairs.on.len() == self.spare_pairs.list.len();
        self.scratch_ids.clear();
        self.scratch_ids.extend_from_slice(&self.particles.id);
        if let Some(sub) = subset {
            self.particles.permute(sub);
        }
        self.grid = CellGrid::covering(&self.particles.pos, 2.0 * rmax + self.reach);
        sort_by_cell(
            &self.grid,
            &self.particles.pos,
            &mut self.order,
            &mut self.cell_start,
            &mut self.cell_of,
        );
        let order = std::mem::take(&mut self.order);
        self.particles.permute(&order);
        self.order = order;
        {
            let ps = &mut self.particles;
            ps.pos_at_build.clear();
            ps.pos_at_build.extend_from_slice(&ps.pos);
        }
        self.idx_of_id.clear();
        self.idx_of_id.resize(self.next_id as usize, u32::MAX);
        for (i, &id) in self.particles.id.iter().enumerate() {
            self.idx_of_id[id as usize] = i as u32;
        }
        let pr = &mut self.pairs;
        pr.list.build(
            &self.grid,
            &self.cell_start,
            &self.particles.pos,
            &self.particles.radius,
            self.reach,
        );
        if let Some(c) = &self.clumps {
            c.drop_internal_pairs(&mut pr.list, &self.particles.id);
        }
        let np = pr.list.len();
        let has_roll = F::Rolling::HAS_STATE;
        let cohesive = F::Normal::COHESIVE;
        fit(&mut pr.xi, np, V3::zeros());
        fit(&mut pr.roll, if has_roll { np } else { 0 }, V3::zeros());
        fit(&mut pr.bonded, if cohesive { np } else { 0 }, false);
        // Pass 1 writes the reaction of every pair that touches; the others
        // must hold NO_REACTION.
        fit(&mut pr.fj, np + 2, NO_REACTION);
        fit(&mut pr.tj, np + 2, NO_REACTION);
        fit(&mut pr.on, np, 0);
        if old_valid && !self.spare_pairs.list.is_empty() {
            // Carry the history of every pair that was active: by ids to the
            // new indices, then a scan of the (short) new row. Each new pair
            // matches at most one old pair, so the writes are disjoint.
            let old = &self.spare_pairs;
            let old_ids = &self.scratch_ids;
            let idx = &self.idx_of_id;
            let list = &pr.list;
            let xi_p = Ptr(pr.xi.as_mut_ptr());
            let roll_p = Ptr(pr.roll.as_mut_ptr());
            let bond_p = Ptr(pr.bonded.as_mut_ptr());
            let on_p = Ptr(pr.on.as_mut_ptr());
            let old_roll = has_roll && old.roll.len() == old.list.len();
            let old_bond = cohesive && old.bonded.len() == old.list.len();
            (0..n_old).into_par_iter().with_min_len(256).for_each(|oi| {
                for k in old.list.row_ptr[oi] as usize..old.list.row_ptr[oi + 1] as usize {
                    if old.on[k] == 0 {
                        continue;
                    }
                    let a = old_ids[oi];
                    let b = old_ids[old.list.partner[k] as usize];
                    let (ni, nj) = (idx[a as usize], idx[b as usize]);
                    if ni == u32::MAX || nj == u32::MAX {
                        continue;
                    }
                    let (row, col, sign) = if ni < nj {
                        (ni as usize, nj, 1.0)
                    } else {
                        (nj as usize, ni, -1.0)
                    };
                    let (s, e) = (list.row_ptr[row] as usize, list.row_ptr[row + 1] as usize);
                    if let Some(q) = list.partner[s..e].iter().position(|&p| p == col) {
                        let kn = s + q;
                        unsafe {
                            *xi_p.at(kn) = old.xi[k] * sign;
                            if old_roll {
                                *roll_p.at(kn) = old.roll[k] * sign;
                            }
                            if old_bond {
                                *bond_p.at(kn) = old.bonded[k];
                            }
                            *on_p.at(kn) = 1;
                        }
                    }
                }
            });
        }
        self.refresh_derived();
        self.update_body_culling();
        self.needs_rebuild = false;
        self.rebuilds += 1;
        self.rebuild_step = self.steps;
        self.wave.hold = false;
        self.wave.saved_valid = false;
        self.rebuild_seconds += t0.elapsed().as_secs_f64();
    }

    /// Values derived from the particles and bodies alone (not saved in
    /// checkpoints): the bodies' bounding radii and whether all particles
    /// have one radius and mass.
    pub(super) fn refresh_derived(&mut self) {
        self.body_bounds.clear();
        self.body_bounds
            .extend(self.bodies.iter().map(|b| b.surface.bounding_radius()));
        self.uniform = {
            let ps = &self.particles;
            match (ps.radius.first(), ps.inv_mass.first()) {
                (Some(&r), Some(&m))
                    if ps.radius.iter().all(|&x| x == r) && ps.inv_mass.iter().all(|&x| x == m) =>
                {
                    Some((r, m))
                }
                _ => None,
            }
        };
    }
}
