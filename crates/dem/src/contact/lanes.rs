//! Hertz–Mindlin with tangential history, and constant-directional-torque
//! rolling or none, for 4W contacts at once (one per lane of [`F<W>`]),
//! with or without energy tracking.
//!
//! Nothing of the law is written here: the normal response
//! ([`HertzMindlin::response`]), the tangential spring with history and
//! Coulomb cap ([`pair_force`]), the constant directional torque
//! ([`constant_directional_torque`]) and the stored energy are the generic
//! functions the scalar kernel ([`super::resolve`]) calls, evaluated on
//! lanes, so each lane is bitwise the scalar result. Lanes with δ ≤ 0 are
//! inactive and their outputs are not used.

#![cfg(target_arch = "x86_64")]

use super::hertz_mindlin::HertzCoeffs;
use super::rolling::constant_directional_torque;
use super::tangential::{pair_force, spring_energy};
use super::{ContactGeometry, PairCoeffs};
use super::{Features, HertzMindlin, RollingLaw};
use crate::simd::{F, M, V};

/// Pair coefficients and Δt in every lane.
#[derive(Clone, Copy)]
pub struct Coeffs<const W: usize> {
    hertz: HertzCoeffs<F<W>>,
    mu: F<W>,
    mu_r: F<W>,
    dt: F<W>,
}

impl<const W: usize> Coeffs<W> {
    /// Broadcasts `c` and `dt`.
    #[inline(always)]
    pub fn new(c: &PairCoeffs, dt: f64) -> Self {
        Coeffs {
            hertz: HertzCoeffs::of(c),
            mu: F::splat(c.mu),
            mu_r: F::splat(c.mu_r),
            dt: F::splat(dt),
        }
    }
}

/// Kinematics of 4W contacts.
pub type Geometry<const W: usize> = ContactGeometry<F<W>>;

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
    let p = pair_force(
        g,
        xi,
        #[inline(always)]
        |delta, vn| HertzMindlin::response(&c.hertz, g.r_eff, g.m_eff, delta, vn),
        #[inline(always)]
        |delta| HertzMindlin::stiffness(&c.hertz, g.r_eff, delta),
        c.mu,
        c.dt,
        Ft::ENERGY,
    );
    let mut dissipated = [p.dissipated_damping, p.dissipated_friction, zero];
    let mut stored = zero;
    if Ft::ENERGY {
        // HertzMindlin::stored_energy + ½ kₜ |ξ|², as `stored_energy` sums it.
        let normal = HertzMindlin::elastic_energy(&c.hertz, g.r_eff, g.delta);
        stored = normal + spring_energy(p.normal.kt, p.xi);
    }
    let rolling_torque = if Ft::Rolling::ENABLED {
        let (m, d) = constant_directional_torque(c.mu_r, g, p.normal_force, c.dt);
        if Ft::ENERGY {
            dissipated[2] = d;
        }
        m
    } else {
        V::zero()
    };
    Output {
        force: p.force,
        tangential: p.tangential,
        rolling_torque,
        xi: p.xi,
        active: g.delta.gt(zero),
        dissipated,
        stored,
    }
}

#[cfg(test)]
mod tests {
    //! Each lane of [`resolve_lanes`] against [`super::super::resolve`],
    //! bit for bit, over random contacts that load, unload, slide, start
    //! fresh or barely touch.

    use super::*;
    use crate::contact::{
        resolve, stored_energy, ConstantDirectionalTorque, ContactGeometry, ContactHistory,
        HertzMindlin, Model, NoRolling,
    };
    use crate::rng::Rng;
    use crate::simd::{Avx, F4, V4};
    use nalgebra::Vector3;

    type V3 = Vector3<f64>;

    fn coeffs() -> PairCoeffs {
        let (e_star, g_star, beta) = (3.5e7, 1.4e7, -0.2);
        PairCoeffs {
            e_star,
            g_star,
            beta,
            zeta: -beta,
            mu: 0.5,
            mu_r: 0.1,
            work_of_adhesion: 0.0,
            kn_linear: 1e5,
            kt_ratio_linear: 0.8,
            eta_rolling: 0.3,
            sn_factor: 2.0 * e_star,
            st_factor: 8.0 * g_star,
            hm_damp: -crate::contact::HM_DAMPING_PREFACTOR * beta,
            st_sn_root: (4.0 * g_star / e_star).sqrt(),
        }
    }

    fn vec(rng: &mut Rng, s: f64) -> V3 {
        V3::new(rng.range(-s, s), rng.range(-s, s), rng.range(-s, s))
    }

    /// A random contact and history: overlaps from a gap to 1 % of the
    /// radius (some at exactly 0), fresh, small or sliding histories.
    fn contact(rng: &mut Rng) -> (ContactGeometry, V3) {
        let n = vec(rng, 1.0).normalize();
        let delta = match rng.next_u64() % 8 {
            0 => 0.0,
            1 => -1e-5 * rng.uniform(),
            _ => 1e-5 * rng.uniform(),
        };
        let xi = match rng.next_u64() % 4 {
            0 => V3::zeros(),
            1 => n * 1e-6,
            2 => vec(rng, 1e-4),
            _ => vec(rng, 1e-7),
        };
        let g = ContactGeometry {
            n,
            delta,
            r_eff: rng.range(5e-4, 2e-3),
            m_eff: rng.range(1e-6, 1e-4),
            v_rel: vec(rng, 0.5),
            w_rel: if rng.next_u64().is_multiple_of(4) {
                V3::zeros()
            } else {
                vec(rng, 50.0)
            },
            rolling_inertia: rng.range(1e-13, 1e-11),
        };
        (g, xi)
    }

    fn lanes(x: [f64; 4]) -> F4 {
        // SAFETY: `x` holds four f64.
        unsafe { F4::load4(x.as_ptr()) }
    }

    fn lane_vectors(v: [V3; 4]) -> V4 {
        V {
            x: lanes(v.map(|v| v.x)),
            y: lanes(v.map(|v| v.y)),
            z: lanes(v.map(|v| v.z)),
        }
    }

    fn lane(v: V4, l: usize) -> [u64; 3] {
        [v.x, v.y, v.z].map(|c| c.to_array()[l].to_bits())
    }

    fn bits(v: V3) -> [u64; 3] {
        [v.x, v.y, v.z].map(f64::to_bits)
    }

    fn check<Ft: Features>(seed: u64) {
        let c = coeffs();
        let dt = 2e-6;
        let lc = Coeffs::<1>::new(&c, dt);
        let mut rng = Rng::new(seed);
        let mut compared = 0;
        for _ in 0..2000 {
            let cs: [(ContactGeometry, V3); 4] = std::array::from_fn(|_| contact(&mut rng));
            let g = Geometry {
                n: lane_vectors(cs.map(|c| c.0.n)),
                delta: lanes(cs.map(|c| c.0.delta)),
                r_eff: lanes(cs.map(|c| c.0.r_eff)),
                m_eff: lanes(cs.map(|c| c.0.m_eff)),
                v_rel: lane_vectors(cs.map(|c| c.0.v_rel)),
                w_rel: lane_vectors(cs.map(|c| c.0.w_rel)),
                rolling_inertia: lanes(cs.map(|c| c.0.rolling_inertia)),
            };
            let out = resolve_lanes::<Ft, 1>(&lc, &g, lane_vectors(cs.map(|c| c.1)));
            for (l, (geom, xi)) in cs.iter().enumerate() {
                let mut h = ContactHistory {
                    xi: *xi,
                    ..Default::default()
                };
                let s = resolve::<Ft>(&c, geom, &mut h, dt);
                assert_eq!(s.active, (out.active.bits() >> l) & 1 != 0);
                if !s.active {
                    continue;
                }
                compared += 1;
                assert_eq!(bits(s.force), lane(out.force, l));
                assert_eq!(bits(s.tangential), lane(out.tangential, l));
                assert_eq!(bits(s.rolling_torque), lane(out.rolling_torque, l));
                assert_eq!(bits(h.xi), lane(out.xi, l));
                if Ft::ENERGY {
                    let d = out.dissipated.map(|d| d.to_array()[l].to_bits());
                    let sd = [
                        s.dissipated_damping,
                        s.dissipated_friction,
                        s.dissipated_rolling,
                    ];
                    assert_eq!(sd.map(f64::to_bits), d);
                    let u = stored_energy::<Ft>(&c, geom, &h);
                    assert_eq!(u.to_bits(), out.stored.to_array()[l].to_bits());
                }
            }
        }
        assert!(compared > 4000);
    }

    #[test]
    fn every_lane_is_the_scalar_law_bitwise() {
        if Avx::detect().is_none() {
            return;
        }
        check::<Model<HertzMindlin, NoRolling, false>>(1);
        check::<Model<HertzMindlin, NoRolling, true>>(2);
        check::<Model<HertzMindlin, ConstantDirectionalTorque, false>>(3);
        check::<Model<HertzMindlin, ConstantDirectionalTorque, true>>(4);
    }
}
