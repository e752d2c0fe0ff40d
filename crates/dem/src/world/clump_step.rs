//! One velocity Verlet step of a world of clumps.
//!
//! The same step as for spheres (see the `world` module), with the clumps
//! as the bodies that move:
//! 1. each clump: half kick (v += ½Δt F/m; L += ½Δt τ, or ω += ½Δt τ/I
//!    for an isotropic template, as a sphere), drift of the centre, free
//!    rotation over Δt ([`crate::clump::rotation`]); its components are
//!    placed from the clump (x = X + R b, v = V + ω × R b, ω);
//! 2. the neighbour rebuild when a component moved more than skin/2, the
//!    bodies' motion, and the force passes over the components, unchanged;
//! 3. each clump sums its components' forces, and their torques about its
//!    centre of mass, in component order, less the extra weights (each
//!    component's contacts carry the clump's mass, so each weighs m g);
//!    the second half kick; the components get the full-step velocities.
//!
//! Nothing is deferred or fused (no wavefront groups): the guard sees
//! full-step velocities after every step. A clump of one sphere takes the
//! same operations in the same order as a sphere, so its motion is
//! bitwise a sphere's.

use super::raw::Ptr;
use super::{ChunkAcc, Clumps, World, CHUNK, V3};
use crate::body::BodyMotion;
use crate::clump::rotation::{angular_velocity, free_rotation, spin};
use crate::contact::Features;
use crate::integrate::{drift, half_kick};
use crate::stability::StabilityError;
use rayon::prelude::*;

/// The particle arrays a clump pass writes through (components of
/// different clumps are different particles).
struct ComponentArrays {
    pos: Ptr<V3>,
    vel: Ptr<V3>,
    omega: Ptr<V3>,
}

impl World {
    /// [`World::advance`] for a world of clumps.
    pub(super) fn advance_clumps<F: Features>(&mut self, n: usize) -> Result<(), StabilityError> {
        if !self.forces_valid {
            self.rebuild();
            self.compute_forces::<F>(false)?;
            self.sum_to_clumps();
            self.forces_valid = true;
        }
        for b in &mut self.bodies {
            b.wrench = Default::default();
        }
        let t0 = self.time;
        let dt = self.config.dt;
        for k in 0..n {
            let s = (k + 1) as f64 / n as f64;
            let t = t0 + (k + 1) as f64 * dt;
            self.clump_step::<F>(s, t)?;
        }
        for b in &mut self.bodies {
            if let BodyMotion::Coupled = b.motion {
                b.state = b.interval_end;
                b.interval_start = b.interval_end;
            }
        }
        Ok(())
    }

    fn clump_step<F: Features>(&mut self, s: f64, t: f64) -> Result<(), StabilityError> {
        let dt = self.config.dt;
        let g = V3::from(self.config.gravity);
        self.ensure_chunks();
        let (wg, md) = self.clump_kick_drift(dt, g);
        self.chunk_acc.fill(ChunkAcc::default());
        if md.is_nan() {
            return Err(StabilityError::NonFinite {
                step: self.steps + 1,
            });
        }
        if md > 0.25 * self.skin * self.skin || self.needs_rebuild {
            self.rebuild();
            self.ensure_chunks();
        }
        for b in &mut self.bodies {
            b.update_state(s, t, dt);
        }
        self.compute_forces::<F>(false)?;
        self.sum_to_clumps();
        self.clump_kick(dt);
        self.ledger.work_gravity += wg;
        self.time = t;
        self.steps += 1;
        self.diag.steps = self.steps;
        let every = self.config.guard.every.max(1) as u64;
        if self.steps.is_multiple_of(every) {
            self.guard_check::<F>()?;
        }
        Ok(())
    }

    fn component_arrays(&mut self) -> ComponentArrays {
        let ps = &mut self.particles;
        ComponentArrays {
            pos: Ptr(ps.pos.as_mut_ptr()),
            vel: Ptr(ps.vel.as_mut_ptr()),
            omega: Ptr(ps.omega.as_mut_ptr()),
        }
    }

    /// First half kick, drift and rotation of every clump, its components
    /// placed; returns (work of gravity \[J\], largest squared displacement
    /// of a component since the last rebuild \[m²\], NaN where one is not
    /// finite).
    fn clump_kick_drift(&mut self, dt: f64, g: V3) -> (f64, f64) {
        let arrays = self.component_arrays();
        let idx = &self.idx_of_id[..];
        let pab = &self.particles.pos_at_build[..];
        assert!(idx.len() == self.next_id as usize && pab.len() == self.particles.len());
        let c = self.clumps.as_mut().expect("a world of clumps");
        let nc = c.len().div_ceil(CHUNK).max(1);
        c.chunk_red.resize(nc, (0.0, 0.0));
        let mut red = std::mem::take(&mut c.chunk_red);
        let cs: &mut Clumps = c;
        let (templates, offsets) = (&cs.templates[..], &cs.offset_of_id[..]);
        let (tpl, first, count) = (&cs.template[..], &cs.first_id[..], &cs.count[..]);
        let (force, torque, inv_m, inv_i) = (&cs.force, &cs.torque, &cs.inv_mass, &cs.inv_inertia);
        red.par_iter_mut()
            .zip(cs.pos.par_chunks_mut(CHUNK))
            .zip(cs.vel.par_chunks_mut(CHUNK))
            .zip(cs.orientation.par_chunks_mut(CHUNK))
            .zip(cs.omega.par_chunks_mut(CHUNK))
            .zip(cs.ang_mom.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(ch, (((((r, xs), vs), qs), ws), ls))| {
                let (mut wg, mut md, mut sum) = (0.0, 0.0f64, 0.0f64);
                for l in 0..xs.len() {
                    let k = ch * CHUNK + l;
                    let (x, v, q, w, am) =
                        (&mut xs[l], &mut vs[l], &mut qs[l], &mut ws[l], &mut ls[l]);
                    half_kick(v, &force[k], inv_m[k], dt);
                    let iso = templates[tpl[k] as usize].isotropic();
                    if iso {
                        half_kick(w, &torque[k], inv_i[k].x, dt);
                    } else {
                        *am += torque[k] * (0.5 * dt);
                    }
                    let dx = drift(x, v, dt);
                    if iso {
                        spin(q, w, dt);
                    } else {
                        free_rotation(q, am, &inv_i[k], dt);
                        *w = angular_velocity(q, am, &inv_i[k]);
                    }
                    wg += g.dot(&dx) / inv_m[k];
                    for id in first[k]..first[k] + count[k] {
                        let i = idx[id as usize] as usize;
                        // SAFETY: i < n (an index of the id table); each
                        // component belongs to one clump, each clump to one
                        // task, so no index is written twice.
                        unsafe {
                            if count[k] == 1 {
                                *arrays.pos.at(i) = *x;
                                *arrays.vel.at(i) = *v;
                            } else {
                                let arm = q.transform_vector(&offsets[id as usize]);
                                *arrays.pos.at(i) = *x + arm;
                                *arrays.vel.at(i) = *v + w.cross(&arm);
                            }
                            *arrays.omega.at(i) = *w;
                            let d2 = (*arrays.pos.at(i) - pab[i]).norm_squared();
                            md = md.max(d2);
                            sum += d2;
                        }
                    }
                }
                #[allow(clippy::eq_op)]
                {
                    *r = (wg, md + (sum - sum));
                }
            });
        let wg = red.iter().map(|r| r.0).sum();
        let md = red.iter().fold(
            0.0f64,
            |m, r| if r.1.is_nan() { f64::NAN } else { m.max(r.1) },
        );
        self.clumps.as_mut().expect("present").chunk_red = red;
        (wg, md)
    }

    /// Each clump's force and torque about its centre of mass from its
    /// components' (see the module documentation).
    fn sum_to_clumps(&mut self) {
        let g = V3::from(self.config.gravity);
        let idx = &self.idx_of_id[..];
        let ps = &self.particles;
        let (pf, pt, pp) = (&ps.force[..], &ps.torque[..], &ps.pos[..]);
        let cs = self.clumps.as_mut().expect("a world of clumps");
        let (first, count, inv_m) = (&cs.first_id[..], &cs.count[..], &cs.inv_mass[..]);
        let (x, q, lever) = (&cs.pos[..], &cs.orientation[..], &cs.lever[..]);
        cs.force
            .par_chunks_mut(CHUNK)
            .zip(cs.torque.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(ch, (fs, ts))| {
                for l in 0..fs.len() {
                    let k = ch * CHUNK + l;
                    let i0 = idx[first[k] as usize] as usize;
                    if count[k] == 1 {
                        fs[l] = pf[i0];
                        ts[l] = pt[i0];
                        continue;
                    }
                    let (mut f, mut t) = (V3::zeros(), V3::zeros());
                    for id in first[k]..first[k] + count[k] {
                        let i = idx[id as usize] as usize;
                        f += pf[i];
                        t += pt[i] + (pp[i] - x[k]).cross(&pf[i]);
                    }
                    let weight = g / inv_m[k];
                    fs[l] = f - weight * (count[k] - 1) as f64;
                    ts[l] = t - q[k].transform_vector(&lever[k]).cross(&weight);
                }
            });
    }

    /// Second half kick of every clump; its components get the full-step
    /// velocities.
    fn clump_kick(&mut self, dt: f64) {
        let arrays = self.component_arrays();
        let idx = &self.idx_of_id[..];
        let cs = self.clumps.as_mut().expect("a world of clumps");
        let (templates, offsets) = (&cs.templates[..], &cs.offset_of_id[..]);
        let (tpl, first, count) = (&cs.template[..], &cs.first_id[..], &cs.count[..]);
        let (force, torque, inv_m, inv_i) = (&cs.force, &cs.torque, &cs.inv_mass, &cs.inv_inertia);
        let q = &cs.orientation[..];
        cs.vel
            .par_chunks_mut(CHUNK)
            .zip(cs.omega.par_chunks_mut(CHUNK))
            .zip(cs.ang_mom.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(ch, ((vs, ws), ls))| {
                for l in 0..vs.len() {
                    let k = ch * CHUNK + l;
                    half_kick(&mut vs[l], &force[k], inv_m[k], dt);
                    if templates[tpl[k] as usize].isotropic() {
                        half_kick(&mut ws[l], &torque[k], inv_i[k].x, dt);
                    } else {
                        ls[l] += torque[k] * (0.5 * dt);
                        ws[l] = angular_velocity(&q[k], &ls[l], &inv_i[k]);
                    }
                    for id in first[k]..first[k] + count[k] {
                        let i = idx[id as usize] as usize;
                        // SAFETY: as in `clump_kick_drift`.
                        unsafe {
                            if count[k] == 1 {
                                *arrays.vel.at(i) = vs[l];
                            } else {
                                let arm = q[k].transform_vector(&offsets[id as usize]);
                                *arrays.vel.at(i) = vs[l] + ws[l].cross(&arm);
                            }
                            *arrays.omega.at(i) = ws[l];
                        }
                    }
                }
            });
    }
}
