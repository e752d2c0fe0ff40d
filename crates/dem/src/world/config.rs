//! Scene-wide settings of a world: contact laws, time step, gravity,
//! Verlet skin, guard.

use crate::material::LinearParams;
use crate::stability::GuardConfig;
use serde::{Deserialize, Serialize};

/// Normal contact law of a scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum NormalModel {
    /// Hertz–Mindlin (no slip).
    HertzMindlin,
    /// Hertz–Mindlin with JKR cohesion.
    HertzMindlinJkr,
    /// Linear spring–dashpot.
    Linear,
}

/// Rolling resistance law of a scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum RollingModel {
    /// None.
    None,
    /// Constant directional torque.
    Cdt,
    /// Elastic–plastic spring–dashpot (Ai type C).
    Epsd,
}

/// Scene-wide settings of a world.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldConfig {
    /// Time step Δt \[s\].
    pub dt: f64,
    /// Gravity [m/s²].
    pub gravity: [f64; 3],
    /// Normal law.
    pub normal: NormalModel,
    /// Rolling law.
    pub rolling: RollingModel,
    /// Verlet skin \[m\]; 0 picks 0.1 × the largest diameter.
    pub skin: f64,
    /// Linear-model and EPSD parameters.
    pub linear: LinearParams,
    /// Track dissipation and work for the energy balance (small cost).
    pub track_energy: bool,
    /// Run-time stability guard.
    pub guard: GuardConfig,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            dt: 1e-5,
            gravity: [0.0, 0.0, -9.81],
            normal: NormalModel::HertzMindlin,
            rolling: RollingModel::None,
            skin: 0.0,
            linear: LinearParams::default(),
            track_energy: false,
            guard: GuardConfig::default(),
        }
    }
}
