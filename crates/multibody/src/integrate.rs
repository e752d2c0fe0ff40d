//! Time integrators. All work on the COM state `(x, p, v, ω)`; rotations are
//! updated on SO(3) (exponential map or normalised quaternion stages).
//!
//! * [`Integrator::VelocityVerlet`] — explicit, second order:
//!   `u½ = uₙ + ½h u̇ₙ`, `qₙ₊₁ = qₙ ⊕ h u½` (`p⁺ = exp(h ω½) ⊗ p`),
//!   `u* = uₙ + h u̇ₙ`, `uₙ₊₁ = u½ + ½h u̇(qₙ₊₁, u*)`. Exact for constant
//!   accelerations; reduces to Störmer–Verlet for position-only forces.
//! * [`Integrator::Rk4`] — classic fourth-order Runge–Kutta on
//!   `(ẋ, ṗ, v̇, ω̇) = (v, ½(0,ω)⊗p, a, α)`, quaternion normalised per stage.
//! * [`Integrator::GeneralizedAlpha`] — implicit generalized-α (Chung–Hulbert)
//!   in Lie-group form (Arnold–Brüls) applied to the stabilised index-1
//!   equations, with Newton iterations:
//!   ```text
//!   (1−α_m) aₙ₊₁ + α_m aₙ = (1−α_f) u̇ₙ₊₁ + α_f u̇ₙ
//!   qₙ₊₁ = qₙ ⊕ h (uₙ + h(½−β) aₙ + hβ aₙ₊₁)
//!   uₙ₊₁ = uₙ + h(1−γ) aₙ + hγ aₙ₊₁
//!   u̇ₙ₊₁ = f(qₙ₊₁, uₙ₊₁, tₙ₊₁)
//!   α_m = (2ρ∞−1)/(ρ∞+1), α_f = ρ∞/(ρ∞+1), γ = ½ − α_m + α_f, β = ¼(γ+½)²
//!   ```
//!   The Newton matrix `I − ∂f/∂u̇ₙ₊₁` is formed by finite differences once per
//!   step (so stiff force elements are handled implicitly) and factored by LU.
//!   Iterations stop when `|Δu̇| ≤ tol (1 + |u̇|)`, or when they stagnate at
//!   round-off below `√tol (1 + |u̇|)`.
//!
//! Constraint drift is controlled by [`Stabilization`](crate::Stabilization):
//! projection after each substep and/or Baumgarte terms.

use crate::body::{rotate_world, State};
use crate::linalg::{lu_factor, lu_solve};
use crate::system::{evaluate, StepError, System};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Integration scheme chosen by the caller of [`System::advance`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Integrator {
    /// Explicit second-order velocity-Verlet-like scheme (2 evaluations/step).
    VelocityVerlet,
    /// Classic explicit Runge–Kutta, fourth order (4 evaluations/step).
    Rk4,
    /// Implicit generalized-α with Newton iterations (second order).
    GeneralizedAlpha {
        /// Spectral radius at infinite frequency ρ∞ ∈ [0, 1] (1: no damping).
        rho_inf: f64,
        /// Newton tolerance on the acceleration increment, relative to `1 + |u̇|`.
        tolerance: f64,
        /// Newton iterations allowed per step.
        max_iterations: usize,
    },
}

impl Integrator {
    /// Generalized-α with ρ∞ and default Newton settings (tol 1e-10, 20 iterations).
    pub fn generalized_alpha(rho_inf: f64) -> Self {
        Integrator::GeneralizedAlpha {
            rho_inf,
            tolerance: 1e-10,
            max_iterations: 20,
        }
    }
}

/// Preallocated integrator buffers (scratch), owned by the [`System`].
#[derive(Debug, Clone, Default)]
pub(crate) struct Scratch {
    pub dv: Vec<Vector3<f64>>,
    pub dw: Vec<Vector3<f64>>,
    st0: State,
    st1: State,
    /// RK4 stage derivatives: velocity, angular velocity, acceleration, angular acceleration, quaternion rate.
    kv: [Vec<Vector3<f64>>; 4],
    kw: [Vec<Vector3<f64>>; 4],
    ka: [Vec<Vector3<f64>>; 4],
    kal: [Vec<Vector3<f64>>; 4],
    kq: [Vec<Quaternion<f64>>; 4],
    /// Generalized-α: algorithmic acceleration aₙ, u̇ₙ, unknown X = u̇ₙ₊₁, f(X), Newton matrix.
    /// aₙ and its validity carry over between steps (checkpoints save them).
    pub(crate) a_alg: Vec<f64>,
    pub(crate) a_valid: bool,
    udot_n: Vec<f64>,
    x: Vec<f64>,
    fx: Vec<f64>,
    fx2: Vec<f64>,
    jac: Vec<f64>,
    piv: Vec<usize>,
    delta: Vec<f64>,
}

impl Scratch {
    pub fn new(n: usize, _m: usize) -> Self {
        let v3 = || vec![Vector3::zeros(); n];
        let arr = || [v3(), v3(), v3(), v3()];
        let q = || vec![Quaternion::identity(); n];
        let nn = 6 * n;
        Scratch {
            dv: v3(),
            dw: v3(),
            st0: State::with_len(n),
            st1: State::with_len(n),
            kv: arr(),
            kw: arr(),
            ka: arr(),
            kal: arr(),
            kq: [q(), q(), q(), q()],
            a_alg: vec![0.0; nn],
            a_valid: false,
            udot_n: vec![0.0; nn],
            x: vec![0.0; nn],
            fx: vec![0.0; nn],
            fx2: vec![0.0; nn],
            jac: vec![0.0; nn * nn],
            piv: vec![0; nn],
            delta: vec![0.0; nn],
        }
    }
}

/// `½ (0, ω) ⊗ p`
fn quat_rate(w: &Vector3<f64>, p: &UnitQuaternion<f64>) -> Quaternion<f64> {
    Quaternion::from_imag(*w) * p.into_inner() * 0.5
}

/// One substep `t → t + h`; the system's evaluation cache must hold `u̇(tₙ)`.
/// Returns the Newton iterations used.
pub(crate) fn step(
    sys: &mut System,
    t: f64,
    h: f64,
    integrator: Integrator,
) -> Result<usize, StepError> {
    match integrator {
        Integrator::VelocityVerlet => {
            sys.scratch.a_valid = false;
            verlet(sys, t, h);
            Ok(0)
        }
        Integrator::Rk4 => {
            sys.scratch.a_valid = false;
            rk4(sys, t, h);
            Ok(0)
        }
        Integrator::GeneralizedAlpha {
            rho_inf,
            tolerance,
            max_iterations,
        } => gen_alpha(sys, t, h, rho_inf, tolerance, max_iterations),
    }
}

fn verlet(sys: &mut System, t: f64, h: f64) {
    let n = sys.model.bodies.len();
    let sc = &mut sys.scratch;
    let st = &mut sys.state;
    let ev = &mut sys.ev;
    sc.st1.copy_from(st);
    for b in 0..n {
        let (a, al) = (ev.acc[b], ev.alpha[b]);
        let vh = st.v[b] + a * (0.5 * h);
        let wh = st.w[b] + al * (0.5 * h);
        st.x[b] += vh * h;
        st.p[b] = rotate_world(&st.p[b], &(wh * h));
        sc.st1.x[b] = st.x[b];
        sc.st1.p[b] = st.p[b];
        sc.st1.v[b] = st.v[b] + a * h;
        sc.st1.w[b] = st.w[b] + al * h;
        st.v[b] = vh;
        st.w[b] = wh;
    }
    evaluate(&sys.model, &sc.st1, t + h, &sys.ext, ev);
    for b in 0..n {
        st.v[b] += ev.acc[b] * (0.5 * h);
        st.w[b] += ev.alpha[b] * (0.5 * h);
    }
}

fn rk4(sys: &mut System, t: f64, h: f64) {
    let n = sys.model.bodies.len();
    let sc = &mut sys.scratch;
    let ev = &mut sys.ev;
    sc.st0.copy_from(&sys.state);
    let record = |sc: &mut Scratch, ev: &crate::system::Eval, st: &State, k: usize| {
        for b in 0..n {
            sc.kv[k][b] = st.v[b];
            sc.kw[k][b] = st.w[b];
            sc.ka[k][b] = ev.acc[b];
            sc.kal[k][b] = ev.alpha[b];
            sc.kq[k][b] = quat_rate(&st.w[b], &st.p[b]);
        }
    };
    record(sc, ev, &sys.state, 0);
    let coef = [0.5, 0.5, 1.0];
    for k in 1..4 {
        let c = coef[k - 1] * h;
        for b in 0..n {
            sc.st1.x[b] = sc.st0.x[b] + sc.kv[k - 1][b] * c;
            sc.st1.v[b] = sc.st0.v[b] + sc.ka[k - 1][b] * c;
            sc.st1.w[b] = sc.st0.w[b] + sc.kal[k - 1][b] * c;
            sc.st1.p[b] =
                UnitQuaternion::new_normalize(sc.st0.p[b].into_inner() + sc.kq[k - 1][b] * c);
        }
        evaluate(&sys.model, &sc.st1, t + c, &sys.ext, ev);
        let st1 = std::mem::take(&mut sc.st1);
        record(sc, ev, &st1, k);
        sc.st1 = st1;
    }
    let st = &mut sys.state;
    let w6 = h / 6.0;
    for b in 0..n {
        st.x[b] =
            sc.st0.x[b] + (sc.kv[0][b] + (sc.kv[1][b] + sc.kv[2][b]) * 2.0 + sc.kv[3][b]) * w6;
        st.v[b] =
            sc.st0.v[b] + (sc.ka[0][b] + (sc.ka[1][b] + sc.ka[2][b]) * 2.0 + sc.ka[3][b]) * w6;
        st.w[b] =
            sc.st0.w[b] + (sc.kal[0][b] + (sc.kal[1][b] + sc.kal[2][b]) * 2.0 + sc.kal[3][b]) * w6;
        let dq = (sc.kq[0][b] + (sc.kq[1][b] + sc.kq[2][b]) * 2.0 + sc.kq[3][b]) * w6;
        st.p[b] = UnitQuaternion::new_normalize(sc.st0.p[b].into_inner() + dq);
    }
}

fn gather(ev: &crate::system::Eval, out: &mut [f64]) {
    for b in 0..ev.acc.len() {
        for c in 0..3 {
            out[6 * b + c] = ev.acc[b][c];
            out[6 * b + 3 + c] = ev.alpha[b][c];
        }
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

#[derive(Clone, Copy)]
struct AlphaParams {
    am: f64,
    af: f64,
    gamma: f64,
    beta: f64,
}

impl AlphaParams {
    fn new(rho: f64) -> Self {
        let rho = rho.clamp(0.0, 1.0);
        let am = (2.0 * rho - 1.0) / (rho + 1.0);
        let af = rho / (rho + 1.0);
        let gamma = 0.5 - am + af;
        AlphaParams {
            am,
            af,
            gamma,
            beta: 0.25 * (gamma + 0.5) * (gamma + 0.5),
        }
    }
}

/// Sets `state` to the generalized-α prediction for unknown `x = u̇ₙ₊₁`.
fn ga_trial(
    st: &mut State,
    st0: &State,
    prm: AlphaParams,
    h: f64,
    a_n: &[f64],
    udot_n: &[f64],
    x: &[f64],
) {
    let a1 =
        |i: usize| ((1.0 - prm.af) * x[i] + prm.af * udot_n[i] - prm.am * a_n[i]) / (1.0 - prm.am);
    for b in 0..st0.x.len() {
        let mut dq = [0.0; 6];
        let mut du = [0.0; 6];
        for c in 0..6 {
            let i = 6 * b + c;
            let an = a_n[i];
            let an1 = a1(i);
            dq[c] = h * (0.5 - prm.beta) * an + h * prm.beta * an1;
            du[c] = h * (1.0 - prm.gamma) * an + h * prm.gamma * an1;
        }
        let dv = Vector3::new(dq[0], dq[1], dq[2]);
        let dw = Vector3::new(dq[3], dq[4], dq[5]);
        st.x[b] = st0.x[b] + (st0.v[b] + dv) * h;
        st.p[b] = rotate_world(&st0.p[b], &((st0.w[b] + dw) * h));
        st.v[b] = st0.v[b] + Vector3::new(du[0], du[1], du[2]);
        st.w[b] = st0.w[b] + Vector3::new(du[3], du[4], du[5]);
    }
}

fn gen_alpha(
    sys: &mut System,
    t: f64,
    h: f64,
    rho: f64,
    tol: f64,
    max_it: usize,
) -> Result<usize, StepError> {
    let nn = 6 * sys.model.bodies.len();
    if nn == 0 {
        return Ok(0);
    }
    let prm = AlphaParams::new(rho);
    let sc = &mut sys.scratch;
    let ev = &mut sys.ev;
    gather(ev, &mut sc.udot_n);
    if !sc.a_valid {
        sc.a_alg.copy_from_slice(&sc.udot_n);
        sc.a_valid = true;
    }
    sc.st0.copy_from(&sys.state);
    sc.x.copy_from_slice(&sc.udot_n);
    let t1 = t + h;
    trial_residual(sys, prm, h, t1);
    if !newton_matrix(sys, prm, h, t1) {
        return Err(StepError::SingularIterationMatrix { time: t1 });
    }
    let mut it = 0;
    let mut rebuilds = 0;
    let mut dn_prev = f64::INFINITY;
    loop {
        it += 1;
        let sc = &mut sys.scratch;
        for k in 0..nn {
            sc.delta[k] = sc.fx[k] - sc.x[k];
        }
        lu_solve(&sc.jac, nn, &sc.piv, &mut sc.delta);
        for k in 0..nn {
            sc.x[k] += sc.delta[k];
        }
        trial_residual(sys, prm, h, t1);
        let sc = &mut sys.scratch;
        let dn = norm(&sc.delta);
        let scale = 1.0 + norm(&sc.x);
        // converged, or stagnating at round-off level (ill-conditioned bodies)
        if dn <= tol * scale || (it >= 3 && dn >= 0.5 * dn_prev && dn <= tol.sqrt() * scale) {
            break;
        }
        if it >= max_it || !dn.is_finite() {
            let residual =
                sc.x.iter()
                    .zip(&sc.fx)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    .sqrt();
            sys.state.copy_from(&sc.st0);
            return Err(StepError::NewtonDiverged {
                time: t1,
                iterations: it,
                residual,
            });
        }
        if it >= 2 && dn > 0.5 * dn_prev && rebuilds < 3 {
            // slow convergence (e.g. a force law with a kink): fresh Jacobian at the current iterate
            rebuilds += 1;
            if !newton_matrix(sys, prm, h, t1) {
                return Err(StepError::SingularIterationMatrix { time: t1 });
            }
        }
        dn_prev = dn;
    }
    let sc = &mut sys.scratch;
    for i in 0..nn {
        sc.a_alg[i] = ((1.0 - prm.af) * sc.x[i] + prm.af * sc.udot_n[i] - prm.am * sc.a_alg[i])
            / (1.0 - prm.am);
    }
    Ok(it)
}

/// Forms and factors `I − ∂f/∂X` by forward differences at the current
/// iterate `X` (`scratch.x`, with `scratch.fx = f(X)` already evaluated).
/// Leaves the state at the trial of `X`. Returns `false` if singular.
/// Sets the trial state of the acceleration guess `x`, evaluates the model at
/// `t1` and gathers the resulting accelerations into `fx` (the fixed-point map
/// whose residual `fx − x` Newton drives to zero).
fn trial_residual(sys: &mut System, prm: AlphaParams, h: f64, t1: f64) {
    let sc = &mut sys.scratch;
    ga_trial(
        &mut sys.state,
        &sc.st0,
        prm,
        h,
        &sc.a_alg,
        &sc.udot_n,
        &sc.x,
    );
    evaluate(&sys.model, &sys.state, t1, &sys.ext, &mut sys.ev);
    gather(&sys.ev, &mut sc.fx);
}

fn newton_matrix(sys: &mut System, prm: AlphaParams, h: f64, t1: f64) -> bool {
    let nn = 6 * sys.model.bodies.len();
    let sc = &mut sys.scratch;
    let ev = &mut sys.ev;
    for k in 0..nn {
        let eps = 1e-7 * (1.0 + sc.x[k].abs());
        let keep = sc.x[k];
        sc.x[k] = keep + eps;
        ga_trial(
            &mut sys.state,
            &sc.st0,
            prm,
            h,
            &sc.a_alg,
            &sc.udot_n,
            &sc.x,
        );
        evaluate(&sys.model, &sys.state, t1, &sys.ext, ev);
        gather(ev, &mut sc.fx2);
        sc.x[k] = keep;
        for j in 0..nn {
            let d = if j == k { 1.0 } else { 0.0 };
            sc.jac[j * nn + k] = d - (sc.fx2[j] - sc.fx[j]) / eps;
        }
    }
    let ok = lu_factor(&mut sc.jac, nn, &mut sc.piv);
    ga_trial(
        &mut sys.state,
        &sc.st0,
        prm,
        h,
        &sc.a_alg,
        &sc.udot_n,
        &sc.x,
    );
    evaluate(&sys.model, &sys.state, t1, &sys.ext, ev);
    if !ok {
        sys.state.copy_from(&sc.st0);
    }
    ok
}
