//! Reference problems with closed-form or independently integrated solutions:
//! large-amplitude pendulum, IFToMM A01 and A02, spring–mass–damper, heavy top.

mod common;
use common::*;
use cosim_multibody::*;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

const G: f64 = 9.81;

/// Pendulum: revolute about world z at the origin, bob of mass `m` with small
/// inertia `ic` released at rest from `θ0` (measured from −y).
fn pendulum(l: f64, m: f64, ic: f64, theta0: f64) -> (System, BodyId) {
    let mut b = SystemBuilder::new(Vector3::new(0.0, -G, 0.0));
    let p = Vector3::new(l * theta0.sin(), -l * theta0.cos(), 0.0);
    let bob = b.add_body(body("bob", m, Matrix3::identity() * ic, p));
    b.add_joint(ground_joint(
        "pivot",
        JointKind::Revolute,
        bob,
        Vector3::zeros(),
    ));
    (b.build().unwrap(), bob)
}

/// Scalar reference `I θ̈ = −k sin θ` integrated by RK4 with a tiny step.
fn scalar_pendulum(i: f64, k: f64, theta0: f64, omega0: f64, t_end: f64, n: usize) -> (f64, f64) {
    let h = t_end / n as f64;
    let f = |th: f64| -k / i * th.sin();
    let (mut th, mut om) = (theta0, omega0);
    for _ in 0..n {
        let (k1t, k1o) = (om, f(th));
        let (k2t, k2o) = (om + 0.5 * h * k1o, f(th + 0.5 * h * k1t));
        let (k3t, k3o) = (om + 0.5 * h * k2o, f(th + 0.5 * h * k2t));
        let (k4t, k4o) = (om + h * k3o, f(th + h * k3t));
        th += h / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t);
        om += h / 6.0 * (k1o + 2.0 * k2o + 2.0 * k3o + k4o);
    }
    (th, om)
}

#[test]
fn large_amplitude_pendulum_period_matches_elliptic_integral() {
    let (l, m, ic, th0) = (1.0, 1.0, 1e-4, std::f64::consts::FRAC_PI_2);
    let ip = ic + m * l * l;
    let exact = 4.0 * (ip / (m * G * l)).sqrt() * ellip_k((th0 / 2.0).sin());
    for integ in [
        Integrator::Rk4,
        Integrator::VelocityVerlet,
        Integrator::generalized_alpha(1.0),
    ] {
        let (mut s, bob) = pendulum(l, m, ic, th0);
        assert_eq!(s.dof(), 1);
        let mut prev = (0.0, s.body_state(bob).position.x);
        let mut cross = Vec::new();
        while cross.len() < 3 {
            s.advance(1e-3, 1, integ).unwrap();
            let x = s.body_state(bob).position.x;
            if prev.1 * x < 0.0 {
                cross.push(crossing(prev.0, prev.1, s.time(), x));
            }
            prev = (s.time(), x);
        }
        let period = cross[2] - cross[0];
        let rel = (period - exact) / exact;
        assert!(
            rel.abs() < 1e-4,
            "{integ:?}: period {period}, exact {exact}, rel {rel:e}"
        );
    }
}

#[test]
fn iftomm_a01_simple_pendulum_energy_drift_and_final_position() {
    // A01: 1 m massless rod, 1 kg point mass, released horizontal, 10 s.
    let (l, m, ic) = (1.0, 1.0, 1e-6);
    let th0 = std::f64::consts::FRAC_PI_2;
    let (th_ref, _) = scalar_pendulum(ic + m * l * l, m * G * l, th0, 0.0, 10.0, 400_000);
    for (integ, n, pos_tol, e_tol) in [
        (Integrator::Rk4, 10_000, 1e-7, 1e-8),
        (Integrator::generalized_alpha(1.0), 20_000, 2e-3, 1e-3),
        (Integrator::VelocityVerlet, 20_000, 2e-3, 1e-3),
    ] {
        let (mut s, bob) = pendulum(l, m, ic, th0);
        let e0 = s.energy().mechanical();
        let mut drift: f64 = 0.0;
        for _ in 0..100 {
            let r = s.advance(0.1, n / 100, integ).unwrap();
            drift = drift.max((r.energy.mechanical() - e0).abs());
            assert!(r.constraint_violation < 1e-9);
        }
        let p = s.body_state(bob).position;
        let p_ref = Vector3::new(l * th_ref.sin(), -l * th_ref.cos(), 0.0);
        assert!(
            (p - p_ref).norm() < pos_tol,
            "{integ:?}: {p:?} vs {p_ref:?}"
        );
        assert!(drift < e_tol, "{integ:?}: energy drift {drift}");
    }
}

/// IFToMM A02, N four-bar windows: N+1 vertical cranks pinned to the ground
/// 1 m apart and N horizontal couplers, all 1 m, 1 kg; B0 starts at (0, 1)
/// moving at +1 m/s in x. The horizontal position is singular.
fn n_four_bar(n: usize) -> System {
    let mut b = SystemBuilder::new(Vector3::new(0.0, -G, 0.0));
    let mut cranks = Vec::new();
    for k in 0..=n {
        let x = k as f64;
        let mut d = body(
            "crank",
            1.0,
            rod_inertia(1.0, 1.0),
            Vector3::new(x, 0.5, 0.0),
        );
        d.orientation = rot_z(std::f64::consts::FRAC_PI_2);
        d.angular_velocity = Vector3::new(0.0, 0.0, -1.0);
        d.velocity = Vector3::new(0.5, 0.0, 0.0);
        let c = b.add_body(d);
        b.add_joint(ground_joint(
            "ground",
            JointKind::Revolute,
            c,
            Vector3::new(x, 0.0, 0.0),
        ));
        cranks.push(c);
    }
    for k in 0..n {
        let x = k as f64;
        let mut d = body(
            "coupler",
            1.0,
            rod_inertia(1.0, 1.0),
            Vector3::new(x + 0.5, 1.0, 0.0),
        );
        d.velocity = Vector3::new(1.0, 0.0, 0.0);
        let c = b.add_body(d);
        b.add_joint(JointDef::world(
            "left",
            JointKind::Revolute,
            Some(cranks[k]),
            Some(c),
            Vector3::new(x, 1.0, 0.0),
            Vector3::z(),
        ));
        b.add_joint(JointDef::world(
            "right",
            JointKind::Revolute,
            Some(cranks[k + 1]),
            Some(c),
            Vector3::new(x + 1.0, 1.0, 0.0),
            Vector3::z(),
        ));
    }
    b.build().unwrap()
}

#[test]
fn iftomm_a02_n_four_bar_passes_singular_positions_and_matches_reduced_dynamics() {
    let n = 2;
    let nf = n as f64;
    // parallelogram motion: one angle θ from vertical, B0 = (sin θ, cos θ)
    let i_eff = (nf + 1.0) / 3.0 + nf;
    let k_eff = G * ((nf + 1.0) * 0.5 + nf);
    // I θ̈ = k sin θ  ⇔  scalar_pendulum with θ' = θ − π
    let (th_ref, _) = scalar_pendulum(i_eff, k_eff, std::f64::consts::PI, 1.0, 10.0, 400_000);
    let th_ref = th_ref - std::f64::consts::PI;
    let b0_ref = Vector3::new(th_ref.sin(), th_ref.cos(), 0.0);
    for (integ, steps, tol) in [
        (Integrator::Rk4, 10_000, 1e-3),
        (Integrator::generalized_alpha(0.9), 10_000, 1e-2),
    ] {
        let mut s = n_four_bar(n);
        assert_eq!(s.dof(), 1);
        assert_eq!(
            s.redundant_constraints(),
            5 * (3 * n + 1) - (6 * (2 * n + 1) - 1)
        );
        let e0 = s.energy().mechanical();
        let mut worst: f64 = 0.0;
        let mut drift: f64 = 0.0;
        let mut singular_passes = 0;
        let mut prev_y = 1.0;
        for _ in 0..1000 {
            let r = s.advance(0.01, steps / 1000, integ).unwrap();
            worst = worst.max(r.worst_violation);
            drift = drift.max((r.energy.mechanical() - e0).abs());
            let st = s.body_state(BodyId(0));
            let y = (st.position + st.orientation * Vector3::new(0.5, 0.0, 0.0)).y;
            if prev_y * y < 0.0 {
                singular_passes += 1;
            }
            prev_y = y;
        }
        let st = s.body_state(BodyId(0));
        let b0 = st.position + st.orientation * Vector3::new(0.5, 0.0, 0.0);
        assert!(
            singular_passes >= 4,
            "{integ:?}: only {singular_passes} passes through the horizontal"
        );
        assert!(worst < 1e-6, "{integ:?}: constraint violation {worst}");
        assert!(
            (b0 - b0_ref).norm() < tol,
            "{integ:?}: B0 {b0:?} reference {b0_ref:?}"
        );
        assert!(
            drift < 1e-3 * e0.abs().max(1.0),
            "{integ:?}: energy drift {drift}"
        );
    }
}

#[test]
fn spring_mass_damper_matches_analytic_underdamped_response() {
    let (m, k, c, l0, x0) = (2.0f64, 200.0f64, 4.0f64, 1.0f64, 0.1f64);
    let wn = (k / m).sqrt();
    let zeta = c / (2.0 * (k * m).sqrt());
    let wd = wn * (1.0 - zeta * zeta).sqrt();
    let exact = |t: f64| {
        l0 + x0 * (-zeta * wn * t).exp() * ((wd * t).cos() + zeta * wn / wd * (wd * t).sin())
    };
    for (integ, tol) in [
        (Integrator::Rk4, 1e-9),
        (Integrator::VelocityVerlet, 2e-5),
        (Integrator::generalized_alpha(0.9), 5e-5),
    ] {
        let mut b = SystemBuilder::new(Vector3::zeros());
        let id = b.add_body(body(
            "mass",
            m,
            Matrix3::identity() * 0.01,
            Vector3::new(l0 + x0, 0.0, 0.0),
        ));
        b.add_force(ForceElement::TranslationalSpringDamper {
            name: "smd".into(),
            body_i: None,
            point_i: Vector3::zeros(),
            body_j: Some(id),
            point_j: Vector3::new(l0 + x0, 0.0, 0.0),
            stiffness: k,
            damping: c,
            free_length: l0,
            actuator: TimeFunction::Constant(0.0),
        });
        let mut s = b.build().unwrap();
        let mut worst: f64 = 0.0;
        for _ in 0..300 {
            let r = s.advance(0.01, 10, integ).unwrap();
            worst = worst.max((s.body_state(id).position.x - exact(s.time())).abs());
            assert!(
                r.energy.balance_error.abs() < 1e-4 * 0.5 * k * x0 * x0,
                "{integ:?}: {:?}",
                r.energy
            );
        }
        assert!(worst < tol, "{integ:?}: max error {worst:e}");
        let sf = &s.spring_forces()[0];
        assert_eq!(sf.name, "smd");
        assert!((sf.force - (-k * (sf.length - l0) - c * sf.rate)).abs() < 1e-12);
        let e = s.energy();
        assert!(e.dissipated > 0.99 * 0.5 * k * x0 * x0 - e.mechanical());
    }
}

#[test]
fn heavy_symmetric_top_nutation_bounds_and_period_match_effective_potential() {
    // pivot at the origin (spherical joint), COM at l along the symmetry axis
    let (m, l, it, i3, spin, th0, phidot0) =
        (1.0f64, 0.05f64, 0.002f64, 0.004f64, 40.0f64, 0.5f64, 1.0f64);
    let i1 = it + m * l * l;
    let mut b = SystemBuilder::new(Vector3::new(0.0, 0.0, -G));
    let q0 = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), th0);
    let e3 = q0 * Vector3::z();
    let mut d = BodyDef::new(
        "top",
        m,
        Matrix3::from_diagonal(&Vector3::new(it, it, i3)),
        Vector3::zeros(),
    );
    d.com_offset = Vector3::new(0.0, 0.0, l);
    d.orientation = q0;
    d.angular_velocity = e3 * spin + Vector3::z() * phidot0;
    let top = b.add_body(d);
    b.add_joint(ground_joint(
        "pivot",
        JointKind::Spherical,
        top,
        Vector3::zeros(),
    ));
    let mut s = b.build().unwrap();
    assert_eq!(s.dof(), 3);

    // constants of motion (Goldstein): u = cos θ, u̇² = f(u) = (α − βu)(1 − u²) − (b − a u)²
    let u0 = th0.cos();
    let w3 = spin + phidot0 * u0;
    let a = i3 * w3 / i1;
    let bb = (i1 * phidot0 * (1.0 - u0 * u0) + i3 * w3 * u0) / i1;
    let beta = 2.0 * m * G * l / i1;
    let alpha = phidot0 * phidot0 * (1.0 - u0 * u0) + beta * u0;
    let f = |u: f64| (alpha - beta * u) * (1.0 - u * u) - (bb - a * u).powi(2);
    let mut roots = Vec::new();
    let nseg = 200_000;
    for kseg in 0..nseg {
        let (mut lo, mut hi) = (
            -1.0 + 2.0 * kseg as f64 / nseg as f64,
            -1.0 + 2.0 * (kseg + 1) as f64 / nseg as f64,
        );
        if f(lo) * f(hi) < 0.0 || f(hi) == 0.0 {
            for _ in 0..100 {
                let mid = 0.5 * (lo + hi);
                if f(lo) * f(mid) <= 0.0 {
                    hi = mid
                } else {
                    lo = mid
                }
            }
            roots.push(0.5 * (lo + hi));
        }
    }
    assert_eq!(roots.len(), 2, "{roots:?}");
    let (u1, u2) = (roots[0], roots[1]);
    let u3 = (alpha + a * a) / beta - u1 - u2;
    let t_nut = 4.0 * ellip_k(((u2 - u1) / (u3 - u1)).sqrt()) / (beta * (u3 - u1)).sqrt();
    let (th_min, th_max) = (u2.acos(), u1.acos());

    let dt = 2e-4;
    let mut samples: Vec<(f64, f64)> = vec![(0.0, th0)];
    while s.time() < 8.0 * t_nut {
        let r = s.advance(dt, 1, Integrator::Rk4).unwrap();
        assert!(r.constraint_violation < 1e-10);
        let st = s.body_state(top);
        samples.push((
            s.time(),
            (st.orientation * Vector3::z()).z.clamp(-1.0, 1.0).acos(),
        ));
    }
    // parabolic refinement of the extrema of θ(t)
    let mut maxima = Vec::new();
    let (mut lo, mut hi) = (f64::MAX, f64::MIN);
    for w in samples.windows(3) {
        let (y0, y1, y2) = (w[0].1, w[1].1, w[2].1);
        let is_max = y1 > y0 && y1 >= y2;
        let is_min = y1 < y0 && y1 <= y2;
        if is_max || is_min {
            let den = y0 - 2.0 * y1 + y2;
            let off = 0.5 * (y0 - y2) / den;
            let y = y1 - 0.25 * (y0 - y2) * off;
            if is_max {
                maxima.push(w[1].0 + off * dt);
                hi = hi.max(y);
            } else {
                lo = lo.min(y);
            }
        }
    }
    lo = lo.min(th0);
    assert!((lo - th_min).abs() < 1e-6, "θ_min {lo} vs {th_min}");
    assert!((hi - th_max).abs() < 1e-6, "θ_max {hi} vs {th_max}");
    let period = (maxima[maxima.len() - 1] - maxima[0]) / (maxima.len() - 1) as f64;
    assert!(
        ((period - t_nut) / t_nut).abs() < 1e-4,
        "nutation period {period} vs {t_nut}"
    );
}
