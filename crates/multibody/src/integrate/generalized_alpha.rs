//! Implicit generalized-α (Chung–Hulbert) in Lie-group form (Arnold–Brüls)
//! on the stabilised index-1 equations, solved for the unknown
//! `X = u̇ₙ₊₁` by Newton iterations on the fixed point `X = f(q(X), u(X))`
//! (equations in [`crate::integrate`]).

use crate::body::{rotate_world, State};
use crate::dynamics::{Dynamics, Eval};
use crate::error::StepError;
use crate::linalg::{lu_factor, lu_solve};
use nalgebra::Vector3;

/// Settings of [`generalized_alpha`], from
/// [`Integrator::GeneralizedAlpha`](crate::Integrator::GeneralizedAlpha).
#[derive(Debug, Clone, Copy)]
pub(super) struct AlphaSettings {
    /// Spectral radius at infinite frequency ρ∞ ∈ [0, 1].
    pub rho_inf: f64,
    /// Newton tolerance on `|Δu̇|`, relative to `1 + |u̇|`.
    pub tolerance: f64,
    /// Newton iterations allowed per step.
    pub max_iterations: usize,
}

/// Buffers of [`generalized_alpha`], 6 entries per body (`[v̇, ω̇]`).
#[derive(Debug, Clone, Default)]
pub(crate) struct AlphaScratch {
    /// Algorithmic acceleration aₙ; carries over between steps.
    pub a_alg: Vec<f64>,
    /// Whether `a_alg` holds a value (cleared by the explicit integrators).
    pub a_valid: bool,
    /// State at the start of the step.
    start: State,
    /// `u̇ₙ`.
    udot_n: Vec<f64>,
    /// Newton iterate `X`.
    x: Vec<f64>,
    /// `f(X)`.
    fx: Vec<f64>,
    /// `f(X + ε e_k)` while forming the Newton matrix.
    fx2: Vec<f64>,
    /// LU factors of the Newton matrix `I − ∂f/∂X`, row major.
    jac: Vec<f64>,
    piv: Vec<usize>,
    /// Newton increment `ΔX`.
    delta: Vec<f64>,
}

impl AlphaScratch {
    pub fn new(n: usize) -> Self {
        let nn = 6 * n;
        AlphaScratch {
            a_alg: vec![0.0; nn],
            a_valid: false,
            start: State::with_len(n),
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

/// Method coefficients from ρ∞:
/// `α_m = (2ρ∞−1)/(ρ∞+1)`, `α_f = ρ∞/(ρ∞+1)`, `γ = ½ − α_m + α_f`, `β = ¼(γ+½)²`.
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

/// The step being solved: coefficients, step size `h` \[s\] and end time \[s\].
#[derive(Clone, Copy)]
struct AlphaStep<'a> {
    f: Dynamics<'a>,
    prm: AlphaParams,
    h: f64,
    t1: f64,
}

/// Copies the accelerations of `ev` into `out` as `[v̇, ω̇]` per body.
fn gather(ev: &Eval, out: &mut [f64]) {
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

/// Sets `st` to the generalized-α prediction for unknown `x = u̇ₙ₊₁`.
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

/// Sets the trial state of the iterate `sc.x` and evaluates the model there.
fn evaluate_trial(step: &AlphaStep, st: &mut State, ev: &mut Eval, sc: &AlphaScratch) {
    ga_trial(
        st, &sc.start, step.prm, step.h, &sc.a_alg, &sc.udot_n, &sc.x,
    );
    step.f.evaluate(st, step.t1, ev);
}

/// Sets the trial state of the iterate `sc.x`, evaluates the model at `t1`
/// and gathers the resulting accelerations into `sc.fx` (the fixed-point map
/// whose residual `fx − x` Newton drives to zero).
fn trial_residual(step: &AlphaStep, st: &mut State, ev: &mut Eval, sc: &mut AlphaScratch) {
    evaluate_trial(step, st, ev, sc);
    gather(ev, &mut sc.fx);
}

/// Forms and factors `I − ∂f/∂X` by forward differences at the current
/// iterate `X` (`sc.x`, with `sc.fx = f(X)` already evaluated).
/// Leaves the state at the trial of `X`. Returns `false` if singular (the
/// state is then reset to the start of the step).
fn newton_matrix(step: &AlphaStep, st: &mut State, ev: &mut Eval, sc: &mut AlphaScratch) -> bool {
    let nn = sc.x.len();
    for k in 0..nn {
        let eps = 1e-7 * (1.0 + sc.x[k].abs());
        let keep = sc.x[k];
        sc.x[k] = keep + eps;
        evaluate_trial(step, st, ev, sc);
        gather(ev, &mut sc.fx2);
        sc.x[k] = keep;
        for j in 0..nn {
            let d = if j == k { 1.0 } else { 0.0 };
            sc.jac[j * nn + k] = d - (sc.fx2[j] - sc.fx[j]) / eps;
        }
    }
    let ok = lu_factor(&mut sc.jac, nn, &mut sc.piv);
    evaluate_trial(step, st, ev, sc);
    if !ok {
        st.copy_from(&sc.start);
    }
    ok
}

/// One step `t → t + h`; `ev` holds `u̇ₙ` on entry and `f(X)` at the
/// converged iterate on exit. Returns the Newton iterations used.
pub(super) fn generalized_alpha(
    f: Dynamics,
    st: &mut State,
    ev: &mut Eval,
    sc: &mut AlphaScratch,
    t: f64,
    h: f64,
    settings: &AlphaSettings,
) -> Result<usize, StepError> {
    let nn = 6 * f.bodies();
    if nn == 0 {
        return Ok(0);
    }
    let (tol, max_it) = (settings.tolerance, settings.max_iterations);
    let prm = AlphaParams::new(settings.rho_inf);
    gather(ev, &mut sc.udot_n);
    if !sc.a_valid {
        sc.a_alg.copy_from_slice(&sc.udot_n);
        sc.a_valid = true;
    }
    sc.start.copy_from(st);
    sc.x.copy_from_slice(&sc.udot_n);
    let t1 = t + h;
    let step = AlphaStep { f, prm, h, t1 };
    trial_residual(&step, st, ev, sc);
    if !newton_matrix(&step, st, ev, sc) {
        return Err(StepError::SingularIterationMatrix { time: t1 });
    }
    let mut it = 0;
    let mut rebuilds = 0;
    let mut dn_prev = f64::INFINITY;
    loop {
        it += 1;
        for k in 0..nn {
            sc.delta[k] = sc.fx[k] - sc.x[k];
        }
        lu_solve(&sc.jac, nn, &sc.piv, &mut sc.delta);
        for k in 0..nn {
            sc.x[k] += sc.delta[k];
        }
        trial_residual(&step, st, ev, sc);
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
            st.copy_from(&sc.start);
            return Err(StepError::NewtonDiverged {
                time: t1,
                iterations: it,
                residual,
            });
        }
        if it >= 2 && dn > 0.5 * dn_prev && rebuilds < 3 {
            // slow convergence (e.g. a force law with a kink): fresh Jacobian at the current iterate
            rebuilds += 1;
            if !newton_matrix(&step, st, ev, sc) {
                return Err(StepError::SingularIterationMatrix { time: t1 });
            }
        }
        dn_prev = dn;
    }
    for i in 0..nn {
        sc.a_alg[i] = ((1.0 - prm.af) * sc.x[i] + prm.af * sc.udot_n[i] - prm.am * sc.a_alg[i])
            / (1.0 - prm.am);
    }
    Ok(it)
}
