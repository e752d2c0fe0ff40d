//! What building a scene's multibody model finds that the scene did not
//! say: constraint equations made redundant by joints that over-constrain a
//! body (their reactions are then split arbitrarily), and initial velocities
//! the joints and drivers do not admit (the engine projects them onto the
//! constraints, mass-weighted, before the first step).

use cosim_scene::Scene;

use crate::build_system;

/// A body whose given initial velocity the constraints do not admit.
#[derive(Clone, Debug, PartialEq)]
pub struct ProjectedVelocity {
    /// Index in `bodies`.
    pub body: usize,
    pub name: String,
    /// Given and projected velocity of the reference point [m/s].
    pub velocity: [[f64; 3]; 2],
    /// Given and projected angular velocity [rad/s].
    pub angular_velocity: [[f64; 3]; 2],
}

/// The findings of [`audit_model`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ModelAudit {
    /// Constraint equations of the joints and drivers.
    pub constraints: usize,
    /// Of them, redundant at t = 0 (`m − rank G`).
    pub redundant: usize,
    /// Bodies whose initial velocity was projected.
    pub projected: Vec<ProjectedVelocity>,
}

/// Relative change of a velocity that counts as a projection (the
/// projection itself is exact to rounding).
const PROJECTED_TOLERANCE: f64 = 1e-9;

/// Builds the scene's model as the multibody server does and reports its
/// redundant constraints and projected initial velocities.
pub fn audit_model(scene: &Scene) -> Result<ModelAudit, String> {
    let (system, ids) = build_system(scene)?;
    let changed = |given: [f64; 3], now: [f64; 3]| {
        let scale = 1.0 + given.iter().map(|x| x * x).sum::<f64>().sqrt();
        let diff = (0..3)
            .map(|k| (now[k] - given[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        diff > PROJECTED_TOLERANCE * scale
    };
    let projected = scene
        .bodies
        .iter()
        .zip(&ids)
        .enumerate()
        .filter_map(|(i, (b, id))| {
            let s = system.body_state(*id);
            let (v, w): ([f64; 3], [f64; 3]) = (s.velocity.into(), s.angular_velocity.into());
            (changed(b.velocity, v) || changed(b.angular_velocity, w)).then(|| ProjectedVelocity {
                body: i,
                name: b.name.clone(),
                velocity: [b.velocity, v],
                angular_velocity: [b.angular_velocity, w],
            })
        })
        .collect();
    Ok(ModelAudit {
        constraints: system.constraint_count(),
        redundant: system.redundant_constraints(),
        projected,
    })
}

impl ModelAudit {
    /// One line per finding, for `validate` and the run's log.
    pub fn lines(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.redundant > 0 {
            out.push(format!(
                "multibody: {} of the {} constraint equations are redundant (joints over-constrain \
                 a body; their reactions are split arbitrarily)",
                self.redundant, self.constraints
            ));
        }
        for p in &self.projected {
            out.push(format!(
                "multibody: bodies[{}] ({}): the joints and drivers do not admit its initial \
                 velocity {:?} m/s, angular velocity {:?} rad/s; the run starts from {:?} m/s, \
                 {:?} rad/s (projected onto the constraints)",
                p.body,
                p.name,
                p.velocity[0],
                p.angular_velocity[0],
                p.velocity[1],
                p.angular_velocity[1]
            ));
        }
        out
    }
}
