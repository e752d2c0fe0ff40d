//! Clumps in a world: the rigid bodies (flat arrays by clump index) whose
//! component spheres are particles of the world, and how they are added
//! and removed.
//!
//! Component spheres are ordinary particles (the neighbour list, the
//! contact laws and the history per component pair are those of spheres);
//! a clump's components have consecutive particle ids, and per particle id
//! the world keeps its clump and its offset in the clump's principal frame.
//! Every component carries the clump's whole mass in its contacts (the
//! effective mass of a contact is that of the two bodies) and in its
//! weight, which the sum to the clump corrects (see `clump_step`). A world
//! holds either spheres or clumps, never both.

use super::{ParticleInit, World, V3};
use crate::clump::ClumpTemplate;
use nalgebra::UnitQuaternion;

/// Initial state of one clump.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClumpInit {
    /// Index of the template ([`World::add_clump_template`]).
    pub template: u32,
    /// Volume-equivalent radius: the template's scale \[m\].
    pub radius: f64,
    /// Centre of mass \[m\].
    pub position: V3,
    /// Rotation from the template's principal frame to the world.
    pub orientation: UnitQuaternion<f64>,
    /// Velocity of the centre of mass [m/s].
    pub velocity: V3,
    /// Angular velocity [rad/s].
    pub angular_velocity: V3,
}

/// The clumps of a world (flat arrays by clump index).
#[derive(Clone, Debug, Default)]
pub struct Clumps {
    pub(super) templates: Vec<ClumpTemplate>,
    /// Template of each clump.
    pub template: Vec<u32>,
    /// Volume-equivalent radius \[m\].
    pub radius: Vec<f64>,
    /// Centre of mass \[m\].
    pub pos: Vec<V3>,
    /// Velocity [m/s].
    pub vel: Vec<V3>,
    /// Rotation from the principal frame to the world.
    pub orientation: Vec<UnitQuaternion<f64>>,
    /// Angular velocity [rad/s].
    pub omega: Vec<V3>,
    /// Angular momentum about the centre of mass [kg·m²/s] (unused for an
    /// isotropic template, which integrates ω as a sphere does).
    pub ang_mom: Vec<V3>,
    /// Force of the last step \[N\].
    pub force: Vec<V3>,
    /// Torque about the centre of mass of the last step [N·m].
    pub torque: Vec<V3>,
    /// 1/m [1/kg].
    pub inv_mass: Vec<f64>,
    /// Principal inverse moments of inertia [1/(kg·m²)].
    pub inv_inertia: Vec<V3>,
    /// Particle id of the first component (the others follow).
    pub first_id: Vec<u32>,
    /// Components.
    pub count: Vec<u32>,
    /// Σ of the components' offsets in the principal frame \[m\] (for the
    /// torque of the extra weights).
    pub(super) lever: Vec<V3>,
    /// Clump of each particle id (`u32::MAX`: removed).
    pub(super) clump_of_id: Vec<u32>,
    /// Offset of each particle id in its clump's principal frame \[m\].
    pub(super) offset_of_id: Vec<V3>,
    /// Per chunk of clumps: work of gravity, largest squared displacement.
    pub(super) chunk_red: Vec<(f64, f64)>,
}

impl Clumps {
    /// Number of clumps.
    pub fn len(&self) -> usize {
        self.pos.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }
    /// The templates, by index.
    pub fn templates(&self) -> &[ClumpTemplate] {
        &self.templates
    }
    /// Clump holding the particle with `id`.
    pub fn clump_of(&self, id: u32) -> Option<usize> {
        self.clump_of_id
            .get(id as usize)
            .copied()
            .filter(|&c| c != u32::MAX)
            .map(|c| c as usize)
    }
    /// Kinetic energy of clump `c`, translational and rotational \[J\].
    pub fn kinetic_energy_of(&self, c: usize) -> (f64, f64) {
        let kt = 0.5 * self.vel[c].norm_squared() / self.inv_mass[c];
        let kr = if self.templates[self.template[c] as usize].isotropic() {
            0.5 * self.omega[c].norm_squared() / self.inv_inertia[c].x
        } else {
            0.5 * self.omega[c].dot(&self.ang_mom[c])
        };
        (kt, kr)
    }
}

impl World {
    /// Registers a clump template; returns its index for [`ClumpInit`].
    /// Only a world without sphere particles takes templates.
    pub fn add_clump_template(&mut self, t: ClumpTemplate) -> u32 {
        assert!(
            self.clumps.is_some() || self.particles.is_empty(),
            "a world holds spheres or clumps, not both"
        );
        let c = self.clumps.get_or_insert_with(Default::default);
        c.templates.push(t);
        (c.templates.len() - 1) as u32
    }

    /// The clumps (None: a world of spheres).
    pub fn clumps(&self) -> Option<&Clumps> {
        self.clumps.as_deref()
    }

    /// Adds a clump of the world's material; returns its index. Its
    /// components become particles with consecutive ids.
    pub fn add_clump(&mut self, init: ClumpInit) -> usize {
        let density = self.particle_material.density;
        let clumps = self
            .clumps
            .as_mut()
            .expect("add_clump_template before add_clump");
        let t = clumps.templates[init.template as usize].clone();
        let r = init.radius;
        let m = density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        let j = t.inertia_per_mass();
        let inv_i = if t.isotropic() {
            V3::repeat(1.0 / (0.4 * m * r * r))
        } else {
            V3::from_fn(|k, _| 1.0 / (j[k] * m * r * r))
        };
        let q = init.orientation;
        let w = init.angular_velocity;
        let l = q.transform_vector(&q.inverse_transform_vector(&w).component_div(&inv_i));
        let c = clumps.len();
        clumps.template.push(init.template);
        clumps.radius.push(r);
        clumps.pos.push(init.position);
        clumps.vel.push(init.velocity);
        clumps.orientation.push(q);
        clumps.omega.push(w);
        clumps.ang_mom.push(l);
        clumps.force.push(V3::zeros());
        clumps.torque.push(V3::zeros());
        clumps.inv_mass.push(1.0 / m);
        clumps.inv_inertia.push(inv_i);
        clumps.first_id.push(self.next_id);
        clumps.count.push(t.spheres().len() as u32);
        let mut lever = V3::zeros();
        for s in t.spheres() {
            lever += s.center * r;
        }
        clumps.lever.push(lever);
        let single = t.spheres().len() == 1;
        for s in t.spheres() {
            let offset = s.center * r;
            let arm = q.transform_vector(&offset);
            let p = if single {
                ParticleInit {
                    position: init.position,
                    velocity: init.velocity,
                    angular_velocity: w,
                    radius: r,
                }
            } else {
                ParticleInit {
                    position: init.position + arm,
                    velocity: init.velocity + w.cross(&arm),
                    angular_velocity: w,
                    radius: s.radius * r,
                }
            };
            let clumps = self.clumps.as_mut().expect("present");
            let id = self.next_id as usize;
            clumps.clump_of_id.resize(id + 1, u32::MAX);
            clumps.offset_of_id.resize(id + 1, V3::zeros());
            clumps.clump_of_id[id] = c as u32;
            clumps.offset_of_id[id] = offset;
            self.push_particle(p, m);
        }
        c
    }

    /// Removes every clump with a component for which `keep` (centre,
    /// radius) returns false; the others keep their component ids.
    pub fn retain_clumps(&mut self, keep: impl Fn(&V3, f64) -> bool) {
        self.pass_stored = None;
        if self.needs_rebuild {
            self.rebuild();
        }
        let Some(clumps) = self.clumps.as_mut() else {
            return;
        };
        let ps = &self.particles;
        let mut kept = vec![true; clumps.len()];
        for i in 0..ps.len() {
            if !keep(&ps.pos[i], ps.radius[i]) {
                kept[clumps.clump_of_id[ps.id[i] as usize] as usize] = false;
            }
        }
        let order: Vec<u32> = (0..ps.len())
            .filter(|&i| kept[clumps.clump_of_id[ps.id[i] as usize] as usize])
            .map(|i| i as u32)
            .collect();
        let mut new_index = vec![u32::MAX; clumps.len()];
        let mut next = 0u32;
        for (c, k) in kept.iter().enumerate() {
            if *k {
                new_index[c] = next;
                next += 1;
            }
        }
        for c in clumps.clump_of_id.iter_mut() {
            if *c != u32::MAX {
                *c = new_index[*c as usize];
            }
        }
        fn keep_rows<T>(v: &mut Vec<T>, kept: &[bool]) {
            let mut k = kept.iter();
            v.retain(|_| *k.next().expect("one flag per clump"));
        }
        keep_rows(&mut clumps.template, &kept);
        keep_rows(&mut clumps.radius, &kept);
        keep_rows(&mut clumps.pos, &kept);
        keep_rows(&mut clumps.vel, &kept);
        keep_rows(&mut clumps.orientation, &kept);
        keep_rows(&mut clumps.omega, &kept);
        keep_rows(&mut clumps.ang_mom, &kept);
        keep_rows(&mut clumps.force, &kept);
        keep_rows(&mut clumps.torque, &kept);
        keep_rows(&mut clumps.inv_mass, &kept);
        keep_rows(&mut clumps.inv_inertia, &kept);
        keep_rows(&mut clumps.first_id, &kept);
        keep_rows(&mut clumps.count, &kept);
        keep_rows(&mut clumps.lever, &kept);
        dispatch!(self, rebuild_with_order(Some(&order)));
    }

    /// Sets every velocity and angular velocity (of spheres, clumps and
    /// their components) to zero.
    pub fn stop_particles(&mut self) {
        let ps = &mut self.particles;
        ps.vel.iter_mut().for_each(|v| *v = V3::zeros());
        ps.omega.iter_mut().for_each(|v| *v = V3::zeros());
        if let Some(c) = self.clumps.as_mut() {
            for v in c
                .vel
                .iter_mut()
                .chain(c.omega.iter_mut())
                .chain(c.ang_mom.iter_mut())
            {
                *v = V3::zeros();
            }
        }
    }
}

impl World {
    /// Sets clump `c`'s angular momentum [kg·m²/s] and the force \[N\] and
    /// torque [N·m] of its last step (restarts; see
    /// [`World::set_last_force`] for its components).
    pub fn set_clump_state(&mut self, c: usize, angular_momentum: V3, force: V3, torque: V3) {
        let cs = self.clumps.as_mut().expect("a world of clumps");
        cs.ang_mom[c] = angular_momentum;
        cs.force[c] = force;
        cs.torque[c] = torque;
    }
}
