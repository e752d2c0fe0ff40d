//! Model assembly: [`SystemBuilder`] collects definitions, [`SystemBuilder::build`]
//! turns them into a [`System`] in stages:
//!
//! 1. bodies: mass properties and the initial COM state (`bodies.rs`);
//! 2. joints: markers resolved from the initial pose (`pose.rs`), constraint rows (`joints.rs`);
//! 3. drivers: rheonomic rows after the joints' (`drivers.rs`);
//! 4. force elements attached from the initial poses (`forces.rs`);
//! 5. assembly: initial violation check, projection onto `Φ = 0`, and
//!    `DOF = 6 n_bodies − rank(G)` from the velocity Jacobian (`assembly.rs`).

mod assembly;
mod bodies;
mod drivers;
mod forces;
mod joints;
mod pose;
mod rows;

use crate::body::{finite3, BodyDef, BodyId};
use crate::constraint::Stabilization;
use crate::driver::Driver;
use crate::dynamics::{Eval, Model};
use crate::error::BuildError;
use crate::force::ForceElement;
use crate::joint::{JointDef, JointId};
use crate::system::System;
use nalgebra::Vector3;
use pose::InitialPose;
use rows::RowLayout;

/// Builder of a [`System`].
#[derive(Debug, Clone)]
pub struct SystemBuilder {
    gravity: Vector3<f64>,
    bodies: Vec<BodyDef>,
    joints: Vec<JointDef>,
    forces: Vec<ForceElement>,
    drivers: Vec<Driver>,
    stab: Stabilization,
    assembly_tolerance: f64,
    assemble: bool,
}

impl SystemBuilder {
    /// New model with gravity `g` [m/s²] (world frame, e.g. `(0, 0, −9.81)`).
    pub fn new(gravity: Vector3<f64>) -> Self {
        SystemBuilder {
            gravity,
            bodies: Vec::new(),
            joints: Vec::new(),
            forces: Vec::new(),
            drivers: Vec::new(),
            stab: Stabilization::default(),
            assembly_tolerance: 1e-6,
            assemble: false,
        }
    }

    /// Adds a rigid body.
    pub fn add_body(&mut self, def: BodyDef) -> BodyId {
        self.bodies.push(def);
        BodyId(self.bodies.len() - 1)
    }

    /// Adds a joint.
    pub fn add_joint(&mut self, def: JointDef) -> JointId {
        self.joints.push(def);
        JointId(self.joints.len() - 1)
    }

    /// Adds a force element; returns its index.
    pub fn add_force(&mut self, f: ForceElement) -> usize {
        self.forces.push(f);
        self.forces.len() - 1
    }

    /// Adds a prescribed motion; returns its index.
    pub fn add_driver(&mut self, d: Driver) -> usize {
        self.drivers.push(d);
        self.drivers.len() - 1
    }

    /// Sets the drift control (default: projection, no Baumgarte).
    pub fn stabilization(mut self, s: Stabilization) -> Self {
        self.stab = s;
        self
    }

    /// Allowed initial violation `max |Φ|` [m, rad] (default 1e-6). With
    /// `assemble = true` a larger violation is removed by projection instead of
    /// being reported as an error.
    pub fn assembly(mut self, tolerance: f64, assemble: bool) -> Self {
        self.assembly_tolerance = tolerance;
        self.assemble = assemble;
        self
    }

    /// Index of body `id` (`None` for the ground), checked against the bodies added.
    fn body_index(&self, id: Option<BodyId>, context: &str) -> Result<Option<usize>, BuildError> {
        match id {
            None => Ok(None),
            Some(BodyId(i)) if i < self.bodies.len() => Ok(Some(i)),
            Some(BodyId(i)) => Err(BuildError::UnknownBody {
                context: context.to_string(),
                index: i,
                count: self.bodies.len(),
            }),
        }
    }
    /// [`Self::body_index`] of both bodies of a two-body element.
    fn body_pair(
        &self,
        i: Option<BodyId>,
        j: Option<BodyId>,
        context: &str,
    ) -> Result<(Option<usize>, Option<usize>), BuildError> {
        Ok((self.body_index(i, context)?, self.body_index(j, context)?))
    }

    /// Assembles the system. See [`BuildError`] for what is checked.
    pub fn build(self) -> Result<System, BuildError> {
        let n = self.bodies.len();
        let (bodies, mut state) = self.resolve_bodies()?;
        let mut rows = RowLayout::default();
        let pose = InitialPose {
            bodies: &bodies,
            state: &state,
        };
        let joints = self.resolve_joints(pose, &mut rows)?;
        let drivers = self.resolve_drivers(&joints, pose, &mut rows)?;
        let (elements, springs) = self.resolve_forces(pose)?;
        let model = Model {
            bodies,
            gravity: self.gravity,
            joints,
            prims: rows.prims,
            elements,
            stab: self.stab,
            drivers,
            m: rows.m,
        };
        let mut ev = Eval::new(&model, springs);
        self.check_initial_violation(&model, &state, &mut ev, &rows.names)?;
        self.assemble_initial(&model, &mut state, &mut ev)?;
        let rank = assembly::constraint_rank(&ev.cw, n);
        Ok(System::assembled(model, state, ev, rank))
    }
}
