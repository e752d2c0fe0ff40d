//! The frame around a normal law, written once over [`Real`]: the Mindlin
//! tangential spring with incremental history, its Coulomb cap, and the
//! energy terms of both. The scalar kernel ([`super::resolve`]) evaluates
//! it in `f64`, the AVX lane kernel (`contact::lanes`) four contacts per
//! register, with the same bits.
//!
//! Tangential law: ξ ← P(ξ) + **v**ₜ Δt (P: projection onto the current
//! tangent plane keeping |ξ|), **F**ₜ = −kₜ ξ − cₜ **v**ₜ; if
//! |**F**ₜ| > μ|Fₙ| the force is capped to μ|Fₙ| along its direction and
//! ξ is rescaled to ξ = −**F**ₜ/kₜ so that the spring alone carries the
//! capped force.
//!
//! History under a changing contact radius (so no force and no energy
//! appear without tangential motion): with kₜ,old = kₜ(δ − vₙΔt), when the
//! contact is loading (kₜ grows) ξ is first scaled by kₜ,old/kₜ so the
//! spring force is unchanged (Mindlin–Deresiewicz: new contact annulus
//! carries no traction); when unloading ξ is kept, so the force falls with
//! kₜ and is zero at separation. The energy this releases is counted as
//! friction (micro-slip) dissipation.

use super::real::choose;
use super::{ContactGeometry, NormalResponse, Real, Vector};

/// `v` projected onto the tangent plane of the unit normal `n`, keeping
/// its length (zero when `v` is along `n`; `v` itself when zero).
#[inline(always)]
pub fn project_keep_length<T: Real>(v: T::Vec, n: T::Vec) -> T::Vec {
    let zero = T::splat(0.0);
    let len2 = v.norm_squared();
    choose!(len2.eq(zero), v, {
        let p = v - n.scale(v.dot(n));
        let p2 = p.norm_squared();
        choose!(p2.eq(zero), <T::Vec>::zero(), p.scale((len2 / p2).sqrt()))
    })
}

/// Elastic energy ½ kₜ |ξ|² of the tangential spring \[J\].
#[inline(always)]
pub fn spring_energy<T: Real>(kt: T, xi: T::Vec) -> T {
    T::splat(0.5) * kt * xi.norm_squared()
}

/// Force of one contact (or one per lane) in contact, with its new
/// tangential history.
#[derive(Clone, Copy)]
pub struct PairForce<T: Real> {
    /// The normal law's response at this state.
    pub normal: NormalResponse<T>,
    /// Normal force magnitude Fₙ \[N\], positive repulsive.
    pub normal_force: T,
    /// Total force on *i* \[N\].
    pub force: T::Vec,
    /// Tangential part of the force on *i* \[N\].
    pub tangential: T::Vec,
    /// New tangential spring ξ \[m\].
    pub xi: T::Vec,
    /// Energy dissipated this step by normal and tangential damping \[J\]
    /// (with energy tracking, else 0).
    pub dissipated_damping: T,
    /// Energy dissipated this step by Coulomb sliding and micro-slip \[J\]
    /// (with energy tracking, else 0).
    pub dissipated_friction: T,
}

/// Evaluates a contact in contact with tangential history `xi`: the normal
/// law's response `respond(δ, vₙ)`, its tangential stiffness
/// `stiffness(δ)` = kₜ(δ) [N/m], friction coefficient `mu`, step `dt` \[s\];
/// energies only where `energy` (a constant of the kernel).
#[inline(always)]
pub fn pair_force<T: Real>(
    g: &ContactGeometry<T>,
    xi: T::Vec,
    respond: impl FnOnce(T, T) -> NormalResponse<T>,
    stiffness: impl Fn(T) -> T,
    mu: T,
    dt: T,
    energy: bool,
) -> PairForce<T> {
    let zero = T::splat(0.0);
    let n = g.n;
    let vn = g.v_rel.dot(n);
    let resp = respond(g.delta, vn);
    let (kt, ct) = (resp.kt, resp.ct);
    let fn_total = resp.elastic + resp.damping;

    let vt = g.v_rel - n.scale(vn);
    let xi_rot = project_keep_length::<T>(xi, n);
    // kₜ grows with δ, so kₜ,old < kₜ needs δ − vₙΔt < δ (loading); when
    // unloading, kₜ,old is needed only for the energy balance (a fresh
    // contact, ξ = 0, scales a zero vector either way).
    let kt_old = if energy {
        stiffness(g.delta - vn * dt)
    } else {
        choose!(vn.le(zero), kt, stiffness(g.delta - vn * dt))
    };
    let xi_proj: T::Vec = choose!(kt_old.lt(kt), xi_rot.scale(kt_old / kt), xi_rot);
    let xi_new = xi_proj + vt.scale(dt);
    let ft = xi_new.scale(-kt) + vt.scale(-ct);
    let limit = mu * fn_total.abs();
    let ft2 = ft.norm_squared();
    let sliding = ft2.gt(limit * limit);
    let ft: T::Vec = choose!(sliding, ft.scale(limit / ft2.sqrt()), ft);
    let xi_new: T::Vec = choose!(
        sliding,
        choose!(kt.gt(zero), (-ft).div(kt), <T::Vec>::zero()),
        xi_new,
    );
    let force = (-n).scale(fn_total) + ft;

    let (mut dissipated_damping, mut dissipated_friction) = (zero, zero);
    if energy {
        let d_damp_n = resp.damping * vn * dt;
        let d_damp_t: T = choose!(sliding, zero, ct * vt.norm_squared() * dt);
        let w_t = -ft.dot(vt) * dt;
        let du_t = T::splat(0.5) * (kt * xi_new.norm_squared() - kt_old * xi_rot.norm_squared());
        dissipated_damping = d_damp_n + d_damp_t;
        dissipated_friction = w_t - du_t - d_damp_t;
    }
    PairForce {
        normal: resp,
        normal_force: fn_total,
        force,
        tangential: ft,
        xi: xi_new,
        dissipated_damping,
        dissipated_friction,
    }
}
