//! Hertz–Mindlin with tangential history, and constant-directional-torque
//! rolling or none, for 4W contacts at once (one per lane of [`F<W>`]),
//! with or without energy tracking.
//!
//! The same equations as [`super::resolve`] with
//! `Model<HertzMindlin, ConstantDirectionalTorque | NoRolling, E>`, in the
//! same operation order; branches become per-lane selects of values that
//! are computed either way, so each lane is bitwise the scalar result (the
//! unselected values may be NaN or infinite; they are discarded). Lanes
//! with δ ≤ 0 are inactive and their outputs are not used.

#![cfg(target_arch = "x86_64")]

use super::PairCoeffs;
use super::{Features, RollingLaw};
use crate::simd::{F, M, V};

/// Pair coefficients and Δt in every lane.
#[derive(Clone, Copy)]
pub struct Coeffs<const W: usize> {
    sn_factor: F<W>,
    st_factor: F<W>,
    hm_damp: F<W>,
    st_sn_root: F<W>,
    mu: F<W>,
    mu_r: F<W>,
    e_star: F<W>,
    dt: F<W>,
}

impl<const W: usize> Coeffs<W> {
    /// Broadcasts `c` and `dt`.
    #[inline(always)]
    pub fn new(c: &PairCoeffs, dt: f64) -> Self {
        Coeffs {
            sn_factor: F::splat(c.sn_factor),
            st_factor: F::splat(c.st_factor),
            hm_damp: F::splat(c.hm_damp),
            st_sn_root: F::splat(c.st_sn_root),
            mu: F::splat(c.mu),
            mu_r: F::splat(c.mu_r),
            e_star: F::splat(c.e_star),
            dt: F::splat(dt),
        }
    }
}

/// Kinematics of 4W contacts (as [`super::ContactGeometry`]).
#[derive(Clone, Copy)]
pub struct Geometry<const W: usize> {
    /// Unit normal from *i* to *j*.
    pub n: V<W>,
    /// Overlap δ \[m\].
    pub delta: F<W>,
    /// R* \[m\].
    pub r_eff: F<W>,
    /// m* \[kg\].
    pub m_eff: F<W>,
    /// Velocity of *i* relative to *j* at the contact point [m/s].
    pub v_rel: V<W>,
    /// ωᵢ − ωⱼ [rad/s].
    pub w_rel: V<W>,
    /// Iᵣ [kg·m²] (used with rolling only).
    pub rolling_inertia: F<W>,
}

/// Result of 4W contact evaluations.
#[derive(Clone, Copy)]
pub struct Output<const W: usize> {
    /// Total force on *i* \[N\].
    pub force: V<W>,
    /// Tangential force on *i* \[N\].
    pub tangential: V<W>,
    /// Rolling torque on *i* [N·m] (+0 without rolling).
    pub rolling_torque: V<W>,
    /// New tangential spring ξ \[m\].
    pub xi: V<W>,
    /// δ > 0.
    pub active: M<W>,
    /// Energy dissipated this step by normal and tangential damping, by
    /// Coulomb sliding (and micro-slip) and by rolling resistance \[J\], as
    /// [`super::ContactOutput`] (with energy tracking only, else 0).
    pub dissipated: [F<W>; 3],
    /// Elastic energy stored after the step, as [`super::stored_energy`]
    /// with ξ = `xi` (with energy tracking only, else 0) \[J\].
    pub stored: F<W>,
}

/// [`super::project_keep_length`] per lane.
#[inline(always)]
fn project_keep_length<const W: usize>(v: V<W>, n: V<W>) -> V<W> {
    let len2 = v.norm_squared();
    let p = v - n.scale(v.dot(n));
    let p2 = p.norm_squared();
    let kept = p.scale((len2 / p2).sqrt());
    len2.eq(F::zero())
        .select_v(v, p2.eq(F::zero()).select_v(V::zero(), kept))
}

/// Evaluates 4W contacts with tangential history `xi` (0 for a fresh
/// contact) under `F` (Hertz–Mindlin, CDT rolling or none; the caller
/// checks): with rolling the constant directional torque is added, with
/// `F::ENERGY` the dissipated energies are returned.
#[inline(always)]
pub fn resolve_lanes<Ft: Features, const W: usize>(
    c: &Coeffs<W>,
    g: &Geometry<W>,
    xi: V<W>,
) -> Output<W> {
    let zero = F::zero();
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
    let fn_total = F::splat(2.0 / 3.0) * sn * g.delta + cn * vn;
    // Tangential spring with history.
    let vt = g.v_rel - n.scale(vn);
    let xi_rot = project_keep_length(xi, n);
    let kt_then = c.st_factor * (g.r_eff * (g.delta - vn * dt).max_zero()).sqrt();
    // Without energy tracking kₜ,old = kₜ while unloading (as `resolve`).
    let kt_old = if Ft::ENERGY {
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
    let xi_cap = kt.gt(zero).select_v((-ft_cap).div(kt), V::zero());
    let ft = sliding.select_v(ft_cap, ft);
    let xi_new = sliding.select_v(xi_cap, xi_new);
    let force = (-n).scale(fn_total) + ft;
    let mut dissipated = [zero; 3];
    let mut stored = zero;
    if Ft::ENERGY {
        // HertzMindlin::stored_energy + ½ kₜ |ξ|², in its operation order.
        let d = g.delta;
        let normal = F::splat(8.0 / 15.0) * c.e_star * g.r_eff.sqrt() * (d * d * d.sqrt());
        stored = normal + F::splat(0.5) * kt * xi_new.norm_squared();
        let d_damp_n = cn * vn * vn * dt;
        let d_damp_t = sliding.select(zero, ct * vt.norm_squared() * dt);
        let w_t = -ft.dot(vt) * dt;
        let du_t = F::splat(0.5) * (kt * xi_new.norm_squared() - kt_old * xi_rot.norm_squared());
        dissipated[0] = d_damp_n + d_damp_t;
        dissipated[1] = w_t - du_t - d_damp_t;
    }
    // Constant directional torque (ConstantDirectionalTorque::torque).
    let rolling_torque = if Ft::Rolling::ENABLED {
        let wr = g.w_rel - n.scale(g.w_rel.dot(n));
        let w = wr.norm_squared().sqrt();
        let limit = c.mu_r * g.r_eff * fn_total.abs();
        let stop = g.rolling_inertia * w;
        let mag = (limit * dt).le(stop).select(limit, stop / dt);
        let m = wr.scale(-mag / w);
        let still = w.le(F::splat(1e-300));
        if Ft::ENERGY {
            dissipated[2] = still.select(zero, mag * w * dt);
        }
        still.select_v(V::zero(), m)
    } else {
        V::zero()
    };
    Output {
        force,
        tangential: ft,
        rolling_torque,
        xi: xi_new,
        active,
        dissipated,
        stored,
    }
}
