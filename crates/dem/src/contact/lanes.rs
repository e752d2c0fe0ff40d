//! Hertz–Mindlin with tangential history, and constant-directional-torque
//! rolling or none, for four contacts at once (one per [`F4`] lane), with
//! or without energy tracking.
//!
//! The same equations as [`super::resolve`] with
//! `Model<HertzMindlin, ConstantDirectionalTorque | NoRolling, E>`, in the
//! same operation order; branches become per-lane selects of values that
//! are computed either way, so each lane is bitwise the scalar result (the
//! unselected values may be NaN or infinite; they are discarded). Lanes
//! with δ ≤ 0 are inactive and their outputs are not used.

#![cfg(target_arch = "x86_64")]

use super::{Features, RollingLaw};
use crate::material::PairCoeffs;
use crate::simd::{F4, M4, V4};

/// Pair coefficients and Δt in every lane.
#[derive(Clone, Copy)]
pub struct Coeffs4 {
    sn_factor: F4,
    st_factor: F4,
    hm_damp: F4,
    st_sn_root: F4,
    mu: F4,
    mu_r: F4,
    e_star: F4,
    dt: F4,
}

impl Coeffs4 {
    /// Broadcasts `c` and `dt`.
    #[inline(always)]
    pub fn new(c: &PairCoeffs, dt: f64) -> Self {
        Coeffs4 {
            sn_factor: F4::splat(c.sn_factor),
            st_factor: F4::splat(c.st_factor),
            hm_damp: F4::splat(c.hm_damp),
            st_sn_root: F4::splat(c.st_sn_root),
            mu: F4::splat(c.mu),
            mu_r: F4::splat(c.mu_r),
            e_star: F4::splat(c.e_star),
            dt: F4::splat(dt),
        }
    }
}

/// Kinematics of four contacts (as [`super::ContactGeometry`]).
#[derive(Clone, Copy)]
pub struct Geometry4 {
    /// Unit normal from *i* to *j*.
    pub n: V4,
    /// Overlap δ [m].
    pub delta: F4,
    /// R* [m].
    pub r_eff: F4,
    /// m* [kg].
    pub m_eff: F4,
    /// Velocity of *i* relative to *j* at the contact point [m/s].
    pub v_rel: V4,
    /// ωᵢ − ωⱼ [rad/s].
    pub w_rel: V4,
    /// Iᵣ [kg·m²] (used with rolling only).
    pub rolling_inertia: F4,
}

/// Result of four contact evaluations.
#[derive(Clone, Copy)]
pub struct Output4 {
    /// Total force on *i* [N].
    pub force: V4,
    /// Tangential force on *i* [N].
    pub tangential: V4,
    /// Rolling torque on *i* [N·m] (+0 without rolling).
    pub rolling_torque: V4,
    /// New tangential spring ξ [m].
    pub xi: V4,
    /// δ > 0.
    pub active: M4,
    /// Energy dissipated this step by normal and tangential damping, by
    /// Coulomb sliding (and micro-slip) and by rolling resistance [J], as
    /// [`super::ContactOutput`] (with energy tracking only, else 0).
    pub dissipated: [F4; 3],
    /// Elastic energy stored after the step, as [`super::stored_energy`]
    /// with ξ = `xi` (with energy tracking only, else 0) [J].
    pub stored: F4,
}

/// [`super::project_keep_length`] per lane.
#[inline(always)]
fn project_keep_length(v: V4, n: V4) -> V4 {
    let len2 = v.norm_squared();
    let p = v - n.scale(v.dot(n));
    let p2 = p.norm_squared();
    let kept = p.scale((len2 / p2).sqrt());
    len2.eq(F4::zero())
        .select_v(v, p2.eq(F4::zero()).select_v(V4::zero(), kept))
}

/// Evaluates four contacts with tangential history `xi` (0 for a fresh
/// contact) under `F` (Hertz–Mindlin, CDT rolling or none; the caller
/// checks): with rolling the constant directional torque is added, with
/// `F::ENERGY` the dissipated energies are returned.
#[inline(always)]
pub fn resolve4<F: Features>(c: &Coeffs4, g: &Geometry4, xi: V4) -> Output4 {
    let zero = F4::zero();
    let dt = c.dt;
    let n = g.n;
    let active = g.delta.gt(zero);
    // Normal response (HertzMindlin::respond).
    let vn = g.v_rel.dot(n);
    let a = (g.r_eff * g.delta).sqrt();
    let sn = c.sn_factor * a;
    let kt = c.st_factor * a;
    let cn = c.hm_damp * (sn * g.m_eff).sqrt();
    let ct = cn * c.st_sn_root;
    let fn_total = F4::splat(2.0 / 3.0) * sn * g.delta + cn * vn;
    // Tangential spring with history.
    let vt = g.v_rel - n.scale(vn);
    let xi_rot = project_keep_length(xi, n);
    let kt_then = c.st_factor * (g.r_eff * (g.delta - vn * dt).max_zero()).sqrt();
    // Without energy tracking kₜ,old = kₜ while unloading (as `resolve`).
    let kt_old = if F::ENERGY {
        kt_then
    } else {
        vn.le(zero).select(kt, kt_then)
    };
    let xi_proj = kt_old.lt(kt).select_v(xi_rot.scale(kt_old / kt), xi_rot);
    let xi_new = xi_proj + vt.scale(dt);
    let ft = xi_new.scale(-kt) + vt.scale(-ct);
    let limit = c.mu * fn_total.abs();
    let ft2 = ft.norm_squared();
    let sliding = ft2.gt(limit * limit);
    let ft_cap = ft.scale(limit / ft2.sqrt());
    let xi_cap = kt.gt(zero).select_v((-ft_cap).div(kt), V4::zero());
    let ft = sliding.select_v(ft_cap, ft);
    let xi_new = sliding.select_v(xi_cap, xi_new);
    let force = (-n).scale(fn_total) + ft;
    let mut dissipated = [zero; 3];
    let mut stored = zero;
    if F::ENERGY {
        // HertzMindlin::stored_energy + ½ kₜ |ξ|², in its operation order.
        let d = g.delta;
        let normal = F4::splat(8.0 / 15.0) * c.e_star * g.r_eff.sqrt() * (d * d * d.sqrt());
        stored = normal + F4::splat(0.5) * kt * xi_new.norm_squared();
        let d_damp_n = cn * vn * vn * dt;
        let d_damp_t = sliding.select(zero, ct * vt.norm_squared() * dt);
        let w_t = -ft.dot(vt) * dt;
        let du_t = F4::splat(0.5) * (kt * xi_new.norm_squared() - kt_old * xi_rot.norm_squared());
        dissipated[0] = d_damp_n + d_damp_t;
        dissipated[1] = w_t - du_t - d_damp_t;
    }
    // Constant directional torque (ConstantDirectionalTorque::torque).
    let rolling_torque = if F::Rolling::ENABLED {
        let wr = g.w_rel - n.scale(g.w_rel.dot(n));
        let w = wr.norm_squared().sqrt();
        let limit = c.mu_r * g.r_eff * fn_total.abs();
        let stop = g.rolling_inertia * w;
        let mag = (limit * dt).le(stop).select(limit, stop / dt);
        let m = wr.scale(-mag / w);
        let still = w.le(F4::splat(1e-300));
        if F::ENERGY {
            dissipated[2] = still.select(zero, mag * w * dt);
        }
        still.select_v(V4::zero(), m)
    } else {
        V4::zero()
    };
    Output4 {
        force,
        tangential: ft,
        rolling_torque,
        xi: xi_new,
        active,
        dissipated,
        stored,
    }
}
