//! The multibody role over an FMU: each coupling interval sets the DEM
//! wrench of the previous interval (zero on the first, or with no DEM side)
//! as the FMU's inputs, calls `fmi2DoStep` (FMI 3.0: `fmi3DoStep`) once over
//! the interval, and publishes the FMU's outputs as the poses at the
//! interval's end.

use std::path::Path;

use cosim_protocol::checkpoint::{decode_payload, encode_payload};
use cosim_protocol::scheme;
use cosim_protocol::server::{Solver, SolverError};
use cosim_protocol::{BodyPose, BodyWrench, Diagnostics, Role};
use cosim_scene::{Scene, Scheme};
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::archive::{unpack, Unpacked};
use crate::co_simulation::CoSimulation;
use crate::instance::Instance;
use crate::instance3::Instance3;
use crate::mapping::{resolve, Axes, MappingFile, Resolved, OUTPUTS};
use crate::model_description::FmiVersion;
use crate::{fmi2, fmi3};

/// How far the FMU's initial outputs may be from the scene's initial state
/// (absolute, in the quantity's SI unit, plus the same relative).
const INITIAL_STATE_TOLERANCE: f64 = 1e-9;

/// What a checkpoint holds: the FMU's serialized state, and its GUID so a
/// state is never handed to another model.
#[derive(Serialize, Deserialize)]
struct SavedState {
    guid: String,
    fmu_state: Vec<u8>,
}

/// Mass properties of a scene body, for the kinetic energy reported.
struct MassProperties {
    mass: f64,
    /// About the CoM, body axes [kg·m²].
    inertia: Matrix3<f64>,
    /// CoM relative to the reference point, body axes \[m\].
    com_offset: Vector3<f64>,
}

/// The multibody role over one FMU instance.
pub struct FmuSolver {
    /// Declared first: the instance (and with it the library) goes before
    /// the folder it was unpacked into.
    instance: Box<dyn CoSimulation>,
    variables: Resolved,
    input_values: Vec<f64>,
    output_values: Vec<f64>,
    mass: Vec<MassProperties>,
    guid: String,
    name: String,
    dem_present: bool,
    scheme: Scheme,
    _unpacked: tempfile::TempDir,
}

fn build_error(e: impl std::fmt::Display) -> SolverError {
    SolverError::Build(e.to_string().into())
}

impl FmuSolver {
    /// Unpacks `fmu` under `scratch`, loads and instantiates it, sets its
    /// parameters from the scene and `mapping`, initialises it and checks
    /// that its outputs start at the scene's initial state.
    pub fn open(
        fmu: &Path,
        scratch: &Path,
        scene: &Scene,
        mapping: &MappingFile,
        params: &[(String, f64)],
    ) -> Result<Self, SolverError> {
        let Unpacked {
            description,
            library,
            resource_uri,
            resource_path,
            folder,
        } = unpack(fmu, scratch).map_err(build_error)?;
        let variables = resolve(&description, scene, mapping, params)
            .map_err(|e| build_error(format!("FMU {}: {e}", fmu.display())))?;
        let with_state = description.can_serialize_state;
        let mut instance: Box<dyn CoSimulation> = match description.version {
            FmiVersion::V2 => {
                let api = fmi2::Api::load(&library, with_state).map_err(build_error)?;
                Box::new(
                    Instance::new(api, &scene.name, &description.guid, &resource_uri)
                        .map_err(build_error)?,
                )
            }
            FmiVersion::V3 => {
                let api = fmi3::Api::load(&library, with_state).map_err(build_error)?;
                Box::new(
                    Instance3::new(api, &scene.name, &description.guid, &resource_path)
                        .map_err(build_error)?,
                )
            }
        };
        instance
            .initialise(0.0, &variables.parameters)
            .map_err(build_error)?;
        if !variables.not_passed.is_empty() {
            eprintln!(
                "cosim-fmu: the FMU has no parameter for these scene values, it keeps its own: {}",
                variables.not_passed.join(", ")
            );
        }
        let mass = scene
            .bodies
            .iter()
            .map(|b| {
                let ([ixx, iyy, izz], [ixy, ixz, iyz]) = (b.inertia, b.inertia_products);
                MassProperties {
                    mass: b.mass,
                    inertia: Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz),
                    com_offset: Vector3::from(b.com_offset),
                }
            })
            .collect();
        let n = scene.bodies.len();
        let mut solver = Self {
            instance,
            input_values: vec![0.0; 6 * n],
            output_values: vec![0.0; OUTPUTS.len() * n],
            variables,
            mass,
            guid: description.guid.clone(),
            name: format!(
                "cosim-fmu {} (FMU {:?}, FMI {}{})",
                env!("CARGO_PKG_VERSION"),
                description.model_name,
                description.fmi_version,
                description
                    .generation_tool
                    .as_ref()
                    .map(|t| format!(", generated by {t}"))
                    .unwrap_or_default()
            ),
            dem_present: scene.needs_dem(),
            scheme: scene.coupling.scheme,
            _unpacked: folder,
        };
        solver.read_outputs().map_err(SolverError::Build)?;
        solver.check_initial_state(scene)?;
        Ok(solver)
    }

    /// Every output (`fmi2GetReal`, `fmi3GetFloat64`), refusing a non-finite
    /// one by name.
    fn read_outputs(&mut self) -> Result<(), cosim_protocol::solver::Source> {
        self.instance
            .get_real(&self.variables.outputs, &mut self.output_values)?;
        if let Some(i) = self.output_values.iter().position(|v| !v.is_finite()) {
            return Err(format!(
                "FMU output {:?} is {}",
                self.variables.output_names[i], self.output_values[i]
            )
            .into());
        }
        Ok(())
    }

    /// The pose of body `i` from the last outputs read, in the protocol's
    /// frames (angular velocity turned into world axes when needed).
    fn pose(&self, i: usize) -> BodyPose {
        let o = &self.output_values[i * OUTPUTS.len()..(i + 1) * OUTPUTS.len()];
        let q = [o[3], o[4], o[5], o[6]];
        let w = Vector3::new(o[10], o[11], o[12]);
        let w = match self.variables.angular_velocity_axes {
            Axes::World => w,
            Axes::Body => rotation(q).transform_vector(&w),
        };
        BodyPose {
            body_id: i as u32,
            reserved: 0,
            position: [o[0], o[1], o[2]],
            orientation: q,
            velocity: [o[7], o[8], o[9]],
            angular_velocity: w.into(),
        }
    }

    fn check_initial_state(&self, scene: &Scene) -> Result<(), SolverError> {
        for (i, body) in scene.bodies.iter().enumerate() {
            let pose = self.pose(i);
            let scene_q = rotation(body.orientation).into_inner().coords;
            let fmu_q = rotation(pose.orientation).into_inner().coords;
            let q_gap = (fmu_q - scene_q).norm().min((fmu_q + scene_q).norm());
            let checks: [(&str, &str, [f64; 3], [f64; 3]); 3] = [
                ("position", "x, y, z", pose.position, body.position),
                ("velocity", "vx, vy, vz", pose.velocity, body.velocity),
                (
                    "angular_velocity",
                    "wx, wy, wz",
                    pose.angular_velocity,
                    body.angular_velocity,
                ),
            ];
            let far = |a: f64, b: f64| (a - b).abs() > INITIAL_STATE_TOLERANCE * (1.0 + b.abs());
            for (key, outputs, fmu, want) in checks {
                if fmu.iter().zip(want).any(|(a, b)| far(*a, b)) {
                    return Err(build_error(format!(
                        "the FMU starts body {:?} elsewhere than the scene: its outputs ({outputs}) \
                         give {key} {fmu:?} after initialisation, bodies[{i}].{key} is {want:?}; \
                         give the FMU matching start values (or parameters) or change the scene",
                        body.name
                    )));
                }
            }
            if q_gap > INITIAL_STATE_TOLERANCE {
                return Err(build_error(format!(
                    "the FMU starts body {:?} elsewhere than the scene: its outputs (qw, qx, qy, qz) \
                     give orientation {:?} after initialisation, bodies[{i}].orientation is {:?}",
                    body.name, pose.orientation, body.orientation
                )));
            }
        }
        Ok(())
    }

    /// Kinetic energy of body `i` from the scene's mass properties \[J\].
    fn kinetic_energy(&self, pose: &BodyPose) -> f64 {
        let m = &self.mass[pose.body_id as usize];
        let r = rotation(pose.orientation);
        let w = Vector3::from(pose.angular_velocity);
        let v_com = Vector3::from(pose.velocity) + w.cross(&r.transform_vector(&m.com_offset));
        let w_body = r.inverse_transform_vector(&w);
        0.5 * m.mass * v_com.norm_squared() + 0.5 * w_body.dot(&(m.inertia * w_body))
    }
}

/// The rotation of a (not necessarily unit) quaternion (w, x, y, z).
fn rotation(q: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
}

impl Solver for FmuSolver {
    type Input = BodyWrench;
    type Output = BodyPose;

    fn n_bodies(&self) -> usize {
        self.mass.len()
    }

    fn name(&self) -> String {
        self.name.clone()
    }

    fn input_step(&self, step: u64) -> Option<u64> {
        scheme::input_step(self.scheme, Role::Multibody, self.dem_present, step)
    }

    fn advance(
        &mut self,
        _step: u64,
        t: f64,
        dt: f64,
        input: &[BodyWrench],
        output: &mut Vec<BodyPose>,
    ) -> Result<Diagnostics, SolverError> {
        for i in 0..self.n_bodies() {
            let (f, torque) = input
                .get(i)
                .map(|w| (w.force, Vector3::from(w.torque)))
                .unwrap_or_default();
            let torque = match self.variables.torque_axes {
                Axes::World => torque,
                // The orientation at the interval's start (the last output).
                Axes::Body => rotation(self.pose(i).orientation).inverse_transform_vector(&torque),
            };
            let slot = &mut self.input_values[6 * i..6 * (i + 1)];
            slot[..3].copy_from_slice(&f);
            slot[3..].copy_from_slice(torque.as_slice());
        }
        let step_error = |e: cosim_protocol::solver::Source| {
            SolverError::Step(format!("interval from t = {t} s: {e}").into())
        };
        self.instance
            .set_real(&self.variables.inputs, &self.input_values)
            .map_err(|e| step_error(e.into()))?;
        self.instance
            .do_step(t, dt)
            .map_err(|e| step_error(e.into()))?;
        self.read_outputs().map_err(step_error)?;
        let mut kinetic_energy = 0.0;
        for i in 0..self.n_bodies() {
            let pose = self.pose(i);
            kinetic_energy += self.kinetic_energy(&pose);
            output.push(pose);
        }
        Ok(Diagnostics {
            kinetic_energy,
            dissipated_energy: 0.0,
            contacts: 0,
            max_overlap_ratio: 0.0,
            constraint_violation: 0.0,
            step_wall_s: 0.0,
            values: Vec::new(),
        })
    }

    fn finish(&mut self) -> Result<(), SolverError> {
        Ok(())
    }

    fn supports_checkpoints(&self) -> bool {
        self.instance.can_serialize_state()
    }

    fn save_state(&self) -> Result<Vec<u8>, SolverError> {
        let fmu_state = self
            .instance
            .serialize_state()
            .map_err(|e| SolverError::State(e.into()))?;
        Ok(encode_payload(&SavedState {
            guid: self.guid.clone(),
            fmu_state,
        }))
    }

    fn restore_state(&mut self, state: &[u8]) -> Result<(), SolverError> {
        let saved: SavedState = decode_payload(state)
            .map_err(|e| SolverError::State(format!("FMU state: {e}").into()))?;
        if saved.guid != self.guid {
            return Err(SolverError::State(
                format!(
                    "the checkpoint holds the state of the FMU with GUID {}, this FMU's is {}",
                    saved.guid, self.guid
                )
                .into(),
            ));
        }
        self.instance
            .restore_state(&saved.fmu_state)
            .map_err(|e| SolverError::State(e.into()))?;
        self.read_outputs().map_err(SolverError::State)
    }
}
