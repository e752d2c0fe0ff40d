//! Single-contact closed forms: JKR pull-off, rolling resistance, sliding.
mod common;
use common::*;
use cosim_dem::contact::{
    self, jkr, ContactGeometry, ContactHistory, HertzMindlinJkr, Model, NoRolling, PairCoeffs,
};
use cosim_dem::material::LinearParams;
use cosim_dem::{Material, PairProperties, ParticleInit, RollingModel, World};

#[test]
fn jkr_pull_off_force_is_3_pi_gamma_r_star() {
    let gamma = 0.8;
    let pair = PairProperties {
        restitution: 1.0,
        friction: 0.0,
        rolling_friction: 0.0,
        surface_energy: gamma,
    };
    let c = PairCoeffs::new(&soil(), &soil(), &pair, &LinearParams::default());
    let r_eff = 0.01;
    let gap = jkr::separation_gap(&c, r_eff);
    let mut h = ContactHistory::default();
    let mut min_f = f64::INFINITY;
    let mut last_active_delta = f64::NAN;
    let d0 = 1e-4;
    let steps = 200_000;
    for k in 0..=steps {
        let delta = d0 - (d0 + 1.5 * gap) * k as f64 / steps as f64;
        let g = ContactGeometry {
            n: V3::z(),
            delta,
            r_eff,
            m_eff: 1.0,
            v_rel: V3::zeros(),
            w_rel: V3::zeros(),
            rolling_inertia: 0.0,
        };
        let out =
            contact::resolve::<Model<HertzMindlinJkr, NoRolling, false>>(&c, &g, &mut h, 1e-6);
        if out.active {
            min_f = min_f.min(out.normal_force);
            last_active_delta = delta;
        }
    }
    let pull_off = 3.0 * std::f64::consts::PI * gamma * r_eff;
    assert!(
        rel(-min_f, pull_off) < 1e-3,
        "pull-off {} vs {}",
        -min_f,
        pull_off
    );
    // The bond persists into tension until the JKR separation gap.
    assert!(
        rel(-last_active_delta, gap) < 1e-3,
        "break at {} vs gap {}",
        -last_active_delta,
        gap
    );
}

#[test]
fn jkr_contact_without_adhesion_reduces_to_hertz() {
    let pair = PairProperties {
        restitution: 1.0,
        friction: 0.0,
        rolling_friction: 0.0,
        surface_energy: 0.0,
    };
    let c = PairCoeffs::new(&soil(), &soil(), &pair, &LinearParams::default());
    let a = jkr::contact_radius(&c, 0.01, 1e-4);
    let f = jkr::jkr_force(&c, 0.01, a);
    let hertz = 4.0 / 3.0 * c.e_star * 0.01f64.sqrt() * 1e-4f64.powf(1.5);
    assert!(rel(f, hertz) < 1e-9);
}

fn rolling_world(model: RollingModel, mu_r: f64, u0: f64, spin: bool) -> (World, u32, f64) {
    let mat = Material::from_youngs(5e7, 0.3, 2500.0);
    let r = 0.01;
    let g = 9.81;
    let mut cfg = config(2e-6, g);
    cfg.rolling = model;
    let pair = props(0.2, 0.5, mu_r);
    let mut w = World::new(cfg, mat, pair);
    floor(&mut w, mat, pair);
    let m = mat.density * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    let es = cosim_dem::material::effective_youngs(&mat, &mat);
    let d_eq = (m * g / (4.0 / 3.0 * es * r.sqrt())).powf(2.0 / 3.0);
    let id = w.add_particle(ParticleInit {
        velocity: V3::new(u0, 0.0, 0.0),
        angular_velocity: V3::new(0.0, if spin { u0 / (r - 0.5 * d_eq) } else { 0.0 }, 0.0),
        ..ParticleInit::at_rest(V3::new(0.0, 0.0, r - d_eq), r)
    });
    (w, id, g)
}

fn measure_deceleration(w: &mut World, id: u32, t1: f64, t2: f64) -> f64 {
    let dt = w.dt();
    let n1 = (t1 / dt).round() as usize;
    let n2 = (t2 / dt).round() as usize;
    w.advance(n1).unwrap();
    let i = w.index_of(id).unwrap();
    let u1 = w.particles.vel[i].x;
    w.advance(n2 - n1).unwrap();
    let i = w.index_of(id).unwrap();
    let u2 = w.particles.vel[i].x;
    (u1 - u2) / (t2 - t1)
}

#[test]
fn cdt_rolling_sphere_decelerates_at_five_sevenths_mu_r_g() {
    let mu_r = 0.1;
    let (mut w, id, g) = rolling_world(RollingModel::Cdt, mu_r, 0.5, true);
    let a = measure_deceleration(&mut w, id, 0.02, 0.2);
    let expect = 5.0 / 7.0 * mu_r * g;
    assert!(rel(a, expect) < 0.02, "deceleration {a} vs {expect}");
}

#[test]
fn epsd_rolling_sphere_decelerates_at_five_sevenths_mu_r_g_when_mobilised() {
    let mu_r = 0.1;
    let (mut w, id, g) = rolling_world(RollingModel::Epsd, mu_r, 0.5, true);
    let a = measure_deceleration(&mut w, id, 0.02, 0.2);
    let expect = 5.0 / 7.0 * mu_r * g;
    assert!(rel(a, expect) < 0.02, "deceleration {a} vs {expect}");
}

#[test]
fn sliding_sphere_decelerates_at_mu_g_and_rolls_at_five_sevenths_u0() {
    let u0 = 1.0;
    let (mut w, id, g) = rolling_world(RollingModel::None, 0.0, u0, false);
    let mu = 0.5;
    let a = measure_deceleration(&mut w, id, 0.01, 0.05);
    assert!(
        rel(a, mu * g) < 0.01,
        "sliding deceleration {a} vs {}",
        mu * g
    );
    let t_roll = 2.0 * u0 / (7.0 * mu * g);
    w.advance(((2.0 * t_roll - 0.05) / w.dt()) as usize)
        .unwrap();
    let i = w.index_of(id).unwrap();
    let u = w.particles.vel[i].x;
    assert!(
        rel(u, 5.0 / 7.0 * u0) < 0.01,
        "rolling speed {u} vs {}",
        5.0 / 7.0 * u0
    );
    let r = w.particles.radius[i];
    let w_y = w.particles.omega[i].y;
    assert!(rel(w_y * r, u) < 0.01, "ωR {} vs u {u}", w_y * r);
}

/// Regression for the wavefront groups: a contact that turns non-finite
/// inside a group stops the run at the same step as single steps do.
#[test]
fn a_non_finite_force_inside_a_group_stops_at_its_step() {
    let run = |group: usize| {
        let mut world = World::new(config(1e-5, 0.0), soil(), props(0.5, 0.5, 0.0));
        world.set_wavefront_steps(Some(group));
        let r = 0.01;
        world.add_particle(ParticleInit {
            velocity: V3::new(1.0, 0.0, 0.0),
            ..ParticleInit::at_rest(V3::zeros(), r)
        });
        // Finite until it touches (0.3 mm apart, 10 µm per step).
        world.add_particle(ParticleInit {
            angular_velocity: V3::new(0.0, f64::NAN, 0.0),
            ..ParticleInit::at_rest(V3::new(2.0 * r + 3e-4, 0.0, 0.0), r)
        });
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let err = pool.install(|| world.advance(100)).unwrap_err();
        (err, world.wavefront_groups())
    };
    let (single, _) = run(1);
    let (grouped, (done, rolled_back)) = run(8);
    assert!(
        matches!(single, cosim_dem::stability::StabilityError::NonFinite { step } if step > 20),
        "{single:?}"
    );
    assert_eq!(format!("{single:?}"), format!("{grouped:?}"));
    assert!(
        done > 0 && rolled_back == 1,
        "{done} groups, {rolled_back} rolled back"
    );
}

/// Regression: a particle that touches nothing and whose velocity is not
/// finite drifted to a NaN position without an error (only forces were
/// probed, and the largest displacement drops NaN).
#[test]
fn a_non_finite_position_stops_the_run() {
    for v in [f64::NAN, f64::INFINITY] {
        let mut world = World::new(config(1e-5, 0.0), soil(), props(0.5, 0.5, 0.0));
        world.add_particle(ParticleInit {
            velocity: V3::new(v, 0.0, 0.0),
            ..ParticleInit::at_rest(V3::zeros(), 0.01)
        });
        world.add_particle(ParticleInit::at_rest(V3::new(0.5, 0.0, 0.0), 0.01));
        let err = world.advance(50).unwrap_err();
        assert!(
            matches!(
                err,
                cosim_dem::stability::StabilityError::NonFinite { step: 1 }
            ),
            "{err:?}"
        );
    }
}

#[test]
fn a_non_finite_contact_force_stops_the_step() {
    for (v, w) in [
        (f64::NAN, 0.0),
        (f64::INFINITY, 0.0),
        (0.0, f64::NEG_INFINITY),
    ] {
        let mut world = World::new(config(1e-5, 0.0), soil(), props(0.5, 0.5, 0.0));
        let r = 0.01;
        world.add_particle(ParticleInit::at_rest(V3::zeros(), r));
        world.add_particle(ParticleInit {
            velocity: V3::new(v, 0.0, 0.0),
            angular_velocity: V3::new(0.0, w, 0.0),
            ..ParticleInit::at_rest(V3::new(1.9 * r, 0.0, 0.0), r)
        });
        let err = world.advance(2).unwrap_err();
        assert!(
            matches!(err, cosim_dem::stability::StabilityError::NonFinite { .. }),
            "{err:?}"
        );
    }
}
