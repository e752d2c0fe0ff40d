//! Building a world and changing it between steps: particles, bodies,
//! settings, accessors.

use super::{BodySlot, ParticleInit, StepDiagnostics, World, WorldConfig, BODY_SLOTS, V3};
use super::{PairStore, Particles, Schedule, Wavefront};
use crate::body::{Body, BodyId, BodyState, IntervalWrench, Pose};
use crate::contact::PairCoeffs;
use crate::energy::EnergyLedger;
use crate::material::{Material, PairProperties};
use crate::neighbour::CellGrid;

impl World {
    /// An empty world of particles of `material` interacting with `pair`
    /// properties.
    pub fn new(config: WorldConfig, material: Material, pair: PairProperties) -> Self {
        let pp_coeffs = PairCoeffs::new(&material, &material, &pair, &config.linear);
        World {
            config,
            particle_material: material,
            particle_pair: pair,
            pp_coeffs,
            body_coeffs: Vec::new(),
            particles: Particles::default(),
            bodies: Vec::new(),
            pairs: PairStore::default(),
            idx_of_id: Vec::new(),
            next_id: 0,
            grid: CellGrid::default(),
            order: Vec::new(),
            cell_start: Vec::new(),
            cell_of: Vec::new(),
            needs_rebuild: true,
            chunk_acc: Vec::new(),
            chunk_wrench: Vec::new(),
            time: 0.0,
            steps: 0,
            rebuilds: 0,
            rebuild_seconds: 0.0,
            skin: config.skin,
            reach: 0.0,
            ledger: EnergyLedger::default(),
            energy_reference: None,
            guard_last_energy: None,
            diag: StepDiagnostics::default(),
            forces_valid: false,
            body_gaps: Vec::new(),
            body_bounds: Vec::new(),
            rmax: 0.0,
            body_near: Vec::new(),
            body_cullable: 0,
            kick_pending: false,
            drifted: false,
            scratch_ids: Vec::new(),
            schedule: Schedule::default(),
            pass_stored: None,
            wave: Wavefront::default(),
            rebuild_step: 0,
            spare_pairs: PairStore::default(),
            uniform: None,
            uniform_kernel: true,
            simd_kernel: true,
            clumps: None,
        }
    }

    /// Settings.
    pub fn config(&self) -> &WorldConfig {
        &self.config
    }
    /// Particle material.
    pub fn particle_material(&self) -> &Material {
        &self.particle_material
    }
    /// Particle–particle pair properties.
    pub fn particle_pair(&self) -> &PairProperties {
        &self.particle_pair
    }
    /// Simulation time \[s\].
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Sets the simulation time \[s\] (e.g. after loading a bed).
    pub fn set_time(&mut self, t: f64) {
        self.time = t;
    }
    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Time step \[s\].
    pub fn dt(&self) -> f64 {
        self.config.dt
    }
    /// Changes the time step \[s\] (check it with [`crate::stability`]).
    pub fn set_dt(&mut self, dt: f64) {
        self.config.dt = dt;
    }
    /// Diagnostics of the last step.
    pub fn diagnostics(&self) -> StepDiagnostics {
        self.diag
    }
    /// Lets pass 1 use (`true`, the default) or not the kernel specialised
    /// for particles of one radius and mass; results are the same either
    /// way (for tests).
    #[doc(hidden)]
    pub fn set_uniform_kernel(&mut self, on: bool) {
        self.uniform_kernel = on;
    }
    /// Steps per group swept together on one thread (see the `wavefront`
    /// module; results are bitwise those of single steps): `None` (the
    /// default) groups 8 where the state is 32 MiB or more, `Some(1)`
    /// never groups.
    pub fn set_wavefront_steps(&mut self, steps: Option<usize>) {
        self.wave.steps = steps;
    }

    /// Whether a group is tried only where the displacement since the last
    /// rebuild, extrapolated, stays under half the skin (`true`, the
    /// default); `false` tries every eligible group, so groups that need a
    /// rebuild are rolled back (for tests).
    #[doc(hidden)]
    pub fn set_wavefront_prediction(&mut self, on: bool) {
        self.wave.try_all = !on;
    }

    /// Groups of steps completed and rolled back (and then run step by
    /// step) so far.
    pub fn wavefront_groups(&self) -> (u64, u64) {
        (self.wave.completed, self.wave.rolled_back)
    }

    /// Lets pass 1 use (`true`, the default) or not its AVX copy on CPUs
    /// that have AVX; results are the same either way (for tests).
    #[doc(hidden)]
    pub fn set_simd_kernel(&mut self, on: bool) {
        self.simd_kernel = on;
    }
    /// Seconds spent rebuilding neighbour lists so far.
    pub fn rebuild_seconds(&self) -> f64 {
        self.rebuild_seconds
    }
    /// Verlet skin \[m\] of the last neighbour rebuild (before the first,
    /// the configured one: 0 for the default).
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// Replaces the particle–particle properties (e.g. after settling with
    /// boosted damping); contact history is kept.
    pub fn set_particle_pair(&mut self, pair: PairProperties) {
        self.pass_stored = None;
        self.particle_pair = pair;
        self.pp_coeffs = PairCoeffs::new(
            &self.particle_material,
            &self.particle_material,
            &pair,
            &self.config.linear,
        );
        self.needs_rebuild = true;
    }

    /// Adds a particle of the world's material; returns its id.
    pub fn add_particle(&mut self, p: ParticleInit) -> u32 {
        assert!(
            self.clumps.is_none(),
            "a world holds spheres or clumps, not both"
        );
        let m =
            self.particle_material.density * 4.0 / 3.0 * std::f64::consts::PI * p.radius.powi(3);
        self.push_particle(p, m)
    }

    /// Adds a particle of mass `m` \[kg\] (a sphere, or a clump's component
    /// carrying the clump's mass); returns its id.
    pub(super) fn push_particle(&mut self, p: ParticleInit, m: f64) -> u32 {
        self.pass_stored = None;
        let id = self.next_id;
        self.next_id += 1;
        let ps = &mut self.particles;
        ps.pos.push(p.position);
        ps.vel.push(p.velocity);
        ps.omega.push(p.angular_velocity);
        ps.force.push(V3::zeros());
        ps.torque.push(V3::zeros());
        ps.radius.push(p.radius);
        ps.inv_mass.push(1.0 / m);
        ps.inv_inertia.push(1.0 / (0.4 * m * p.radius * p.radius));
        ps.id.push(id);
        ps.body_slots.push([BodySlot::default(); BODY_SLOTS]);
        ps.pos_at_build.push(p.position);
        self.needs_rebuild = true;
        self.forces_valid = false;
        id
    }

    /// Removes every particle for which `keep` returns false (ids of the
    /// others are kept).
    pub fn retain_particles(&mut self, keep: impl Fn(&V3, f64) -> bool) {
        self.pass_stored = None;
        let order: Vec<u32> = (0..self.particles.len())
            .filter(|&i| keep(&self.particles.pos[i], self.particles.radius[i]))
            .map(|i| i as u32)
            .collect();
        dispatch!(self, rebuild_with_order(Some(&order)));
    }

    /// Sets the force \[N\] and torque [N·m] of the particle at index `i` as
    /// if computed by the last step (restarts), so the next step does not
    /// re-evaluate (and re-increment) contact history.
    pub fn set_last_force(&mut self, i: usize, force: V3, torque: V3) {
        self.pass_stored = None;
        self.particles.force[i] = force;
        self.particles.torque[i] = torque;
    }

    /// Marks the stored forces as valid for the current state (after
    /// [`World::set_last_force`] for every particle).
    pub fn mark_forces_valid(&mut self) {
        if self.needs_rebuild {
            self.rebuild();
        }
        self.forces_valid = true;
    }

    /// Current index of the particle with `id`.
    pub fn index_of(&mut self, id: u32) -> Option<usize> {
        if self.needs_rebuild {
            self.rebuild();
        }
        self.idx_of_id
            .get(id as usize)
            .copied()
            .filter(|&i| i != u32::MAX)
            .map(|i| i as usize)
    }

    /// Adds a body; returns its id.
    pub fn add_body(&mut self, body: Body) -> BodyId {
        self.pass_stored = None;
        self.body_coeffs.push(PairCoeffs::new(
            &self.particle_material,
            &body.material,
            &body.pair,
            &self.config.linear,
        ));
        self.bodies.push(body);
        self.needs_rebuild = true;
        self.forces_valid = false;
        BodyId(self.bodies.len() - 1)
    }

    /// The body `b`.
    pub fn body(&self, b: BodyId) -> &Body {
        &self.bodies[b.0]
    }
    /// The body `b`, mutably (to change its motion mode or state).
    pub fn body_mut(&mut self, b: BodyId) -> &mut Body {
        self.pass_stored = None;
        self.forces_valid = false;
        // The body may be moved or change motion mode: refresh the culling.
        self.needs_rebuild = true;
        &mut self.bodies[b.0]
    }
    /// Number of bodies.
    pub fn body_count(&self) -> usize {
        self.bodies.len()
    }

    /// Sets the state a coupled body reaches at the end of the next
    /// [`World::advance`] (pose, linear velocity [m/s], angular velocity
    /// [rad/s]). The interval starts from the body's current state.
    pub fn set_body_target(&mut self, b: BodyId, end_pose: Pose, end_lin_vel: V3, end_ang_vel: V3) {
        let body = &mut self.bodies[b.0];
        body.interval_start = body.state;
        body.interval_end = BodyState {
            pose: end_pose,
            linear_velocity: end_lin_vel,
            angular_velocity: end_ang_vel,
        };
    }

    /// Mean/peak load of the particles on body `b` over the last `advance`.
    pub fn body_wrench(&self, b: BodyId) -> IntervalWrench {
        self.bodies[b.0].wrench.wrench()
    }

    /// Instantaneous force \[N\] and torque [N·m] on body `b` at the last step.
    pub fn body_instant_wrench(&self, b: BodyId) -> (V3, V3) {
        let w = &self.bodies[b.0].wrench;
        (w.last_force, w.last_torque)
    }
}
