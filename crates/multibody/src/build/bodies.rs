//! Stage 1 of the build: mass properties and the initial COM state.
//!
//! The user gives the reference point `r`, orientation `p` and their rates;
//! the COM state is `x = r + R c`, `v_c = v_r + ω × (R c)` (see
//! [`crate::body`]). The inertia `J` must be symmetric positive definite:
//! `max |J − Jᵀ| ≤ 1e-9 s` and `λ_min(sym J) > 1e-14 s` with `s = max |λ|`.

use super::{finite3, SystemBuilder};
use crate::body::{BodyDef, RigidBody, State};
use crate::error::BuildError;
use nalgebra::UnitQuaternion;

/// Checks one body definition and returns its mass properties.
fn rigid_body(d: &BodyDef) -> Result<RigidBody, BuildError> {
    if !(d.mass.is_finite() && d.mass > 0.0) {
        return Err(BuildError::InvalidMass {
            body: d.name.clone(),
            mass: d.mass,
        });
    }
    let all_finite = d.inertia.iter().all(|c| c.is_finite())
        && finite3(&d.com_offset)
        && finite3(&d.position)
        && finite3(&d.velocity)
        && finite3(&d.angular_velocity)
        && d.orientation.coords.iter().all(|c| c.is_finite());
    if !all_finite {
        return Err(BuildError::NonFinite {
            what: format!("body '{}' definition", d.name),
        });
    }
    let asym = (d.inertia - d.inertia.transpose()).abs().max();
    let sym = 0.5 * (d.inertia + d.inertia.transpose());
    let eig = sym.symmetric_eigenvalues();
    let scale = eig.abs().max();
    let singular = || BuildError::SingularInertia {
        body: d.name.clone(),
        eigenvalues: [eig[0], eig[1], eig[2]],
        asymmetry: asym,
    };
    if asym > 1e-9 * scale || eig.min() <= 1e-14 * scale || scale == 0.0 {
        return Err(singular());
    }
    let inertia_inv = sym.try_inverse().ok_or_else(singular)?;
    Ok(RigidBody {
        name: d.name.clone(),
        mass: d.mass,
        inertia: sym,
        inertia_inv,
        com_offset: d.com_offset,
    })
}

impl SystemBuilder {
    /// Mass properties of all bodies and their initial COM state.
    pub(super) fn resolve_bodies(&self) -> Result<(Vec<RigidBody>, State), BuildError> {
        let n = self.bodies.len();
        let mut bodies = Vec::with_capacity(n);
        let mut state = State::with_len(n);
        for (b, d) in self.bodies.iter().enumerate() {
            let rb = rigid_body(d)?;
            let q = UnitQuaternion::new_normalize(d.orientation.into_inner());
            let (x, v) = rb.com_from_reference(&d.position, &q, &d.velocity, &d.angular_velocity);
            state.x[b] = x;
            state.p[b] = q;
            state.v[b] = v;
            state.w[b] = d.angular_velocity;
            bodies.push(rb);
        }
        Ok((bodies, state))
    }
}
