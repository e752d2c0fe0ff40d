//! The interface Jacobian of a body: how the particles' load on it changes
//! with its pose and velocity, at the current state.
//!
//! Per active contact (particle–body slot) with surface normal **n** (from
//! the body towards the particle), contact point **p** and lever arm
//! **r** = **p** − **x** about the body reference point **x**, a small body
//! motion (d**x**, d**θ**) moves the body's material point at **p** by
//! d**u** = G (d**x**, d**θ**), G = [I, −[**r**]×] (3×6). The contact
//! force on the body changes by −S d**u**, with
//! S = kₙ **n** **n**ᵀ + kₜ (I − **n** **n**ᵀ), kₙ = dFₙ/dδ of the normal law
//! ([`NormalLaw::normal_stiffness`]) and kₜ its tangential stiffness; the
//! wrench about **x** by −Gᵀ S G (d**x**, d**θ**). Damping likewise with
//! cₙ = ∂Fₙ/∂vₙ and cₜ. Summed over the contacts:
//!
//! K = −Σ Gᵀ S G, C = −Σ Gᵀ S_c G (both symmetric, 6×6, rows and columns
//! ordered (x, y, z, θx, θy, θz), world axes).
//!
//! Kept: the normal and tangential springs and dashpots of every contact
//! with their lever arms. Dropped: the geometric stiffness (the contact
//! point and normal turning with the body, the normal rotating with a
//! rolling particle), the change of kₜ and of the damping coefficients with
//! δ, rolling resistance, and the tangential terms of contacts sliding at
//! their Coulomb limit (whose tangential force does not follow the
//! tangential motion). Particles are held where they are: K is the
//! stiffness the body sees over times short against the particles'
//! response.

use super::World;
use crate::body::BodyId;
use crate::contact::{Features, NormalLaw};
use nalgebra::{Matrix3, Matrix6, SMatrix};

/// Relative margin under the Coulomb limit below which a contact counts as
/// sticking: |kₜ ξ| ≥ (1 − this) μ|Fₙ| is sliding.
const SLIDING_MARGIN: f64 = 1e-9;

/// Stiffness and damping of the particle contacts on one body about its
/// reference point (see the module documentation).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BodyJacobian {
    /// K = ∂(F, τ)/∂(x, θ), row-major [N/m, N/rad; N·m/m, N·m/rad].
    pub stiffness: [[f64; 6]; 6],
    /// C = ∂(F, τ)/∂(v, ω), row-major [N·s/m, N·s/rad; N·m·s/m, N·m·s/rad].
    pub damping: [[f64; 6]; 6],
    /// Contacts summed.
    pub contacts: usize,
}

fn rows(m: &Matrix6<f64>) -> [[f64; 6]; 6] {
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

impl World {
    /// The interface Jacobian of body `b` at the current state (the end of
    /// the last `advance`). Reads only.
    pub fn body_jacobian(&self, b: BodyId) -> BodyJacobian {
        dispatch!(self, body_jacobian_impl(b))
    }

    fn body_jacobian_impl<F: Features>(&self, b: BodyId) -> BodyJacobian {
        let ps = &self.particles;
        let body = &self.bodies[b.0];
        let coeffs = &self.body_coeffs[b.0];
        let st = &body.state;
        let (mut k, mut c) = (Matrix6::zeros(), Matrix6::zeros());
        let mut contacts = 0;
        for i in 0..ps.len() {
            for s in ps.body_slots[i]
                .iter()
                .filter(|s| s.key != u64::MAX && (s.key >> 32) as usize == b.0)
            {
                let feature = (s.key & 0xffff_ffff) as u32;
                let (x, r) = (ps.pos[i], ps.radius[i]);
                let local = st
                    .pose
                    .orientation
                    .inverse_transform_vector(&(x - st.pose.position));
                let mut found = None;
                body.surface.sphere_contacts(&local, r, r, &mut |sc| {
                    if sc.feature == feature {
                        found = Some(sc);
                    }
                });
                let Some(sc) = found else { continue };
                let (delta, r_eff) = (sc.overlap, sc.effective_radius(r));
                if !F::Normal::in_contact(coeffs, r_eff, delta, s.hist.bonded) {
                    continue;
                }
                let m_eff = 1.0 / ps.inv_mass[i];
                let ns = st.pose.orientation * sc.normal;
                // The kernel's contact point and relative velocity
                // (particle − body, along the normal from the particle).
                let rc = r - 0.5 * delta;
                let pc = x - ns * rc;
                let arm = pc - st.pose.position;
                let v_rel = ps.vel[i] + (ps.omega[i] * rc).cross(&-ns) - st.point_velocity(&pc);
                // The laws' damping forces are linear in vₙ: the one at
                // vₙ = 1 m/s is the coefficient cₙ [N·s/m].
                let unit = F::Normal::respond(coeffs, r_eff, m_eff, delta, 1.0);
                let kn = F::Normal::normal_stiffness(coeffs, r_eff, delta);
                let fn_total = unit.elastic + unit.damping * v_rel.dot(&-ns);
                let sliding = unit.kt * s.hist.xi.norm()
                    >= (1.0 - SLIDING_MARGIN) * coeffs.mu * fn_total.abs();
                let (kt, ct) = if sliding {
                    (0.0, 0.0)
                } else {
                    (unit.kt, unit.ct)
                };
                let nn = ns * ns.transpose();
                let tt = Matrix3::identity() - nn;
                let sk = nn * kn + tt * kt;
                let sd = nn * unit.damping + tt * ct;
                let mut g = SMatrix::<f64, 3, 6>::zeros();
                g.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&Matrix3::identity());
                g.fixed_view_mut::<3, 3>(0, 3)
                    .copy_from(&(-arm.cross_matrix()));
                k -= g.transpose() * sk * g;
                c -= g.transpose() * sd * g;
                contacts += 1;
            }
        }
        BodyJacobian {
            stiffness: rows(&k),
            damping: rows(&c),
            contacts,
        }
    }
}
