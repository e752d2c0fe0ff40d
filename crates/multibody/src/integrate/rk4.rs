//! Classic fourth-order Runge–Kutta on
//! `(ẋ, ṗ, v̇, ω̇) = (v, ½(0,ω)⊗p, a, α)` (4 evaluations/step), the
//! quaternion normalised at every stage and at the end.

use crate::body::State;
use crate::dynamics::{Dynamics, Eval};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use std::ops::{Add, Mul};

/// Time derivatives of the state at one stage, per body.
#[derive(Debug, Clone, Default)]
struct StageRates {
    /// `ẋ = v` [m/s].
    v: Vec<Vector3<f64>>,
    /// `v̇` [m/s²].
    a: Vec<Vector3<f64>>,
    /// `ω̇` [rad/s²].
    alpha: Vec<Vector3<f64>>,
    /// `ṗ = ½ (0, ω) ⊗ p` [1/s].
    q: Vec<Quaternion<f64>>,
}

impl StageRates {
    fn new(n: usize) -> Self {
        StageRates {
            v: vec![Vector3::zeros(); n],
            a: vec![Vector3::zeros(); n],
            alpha: vec![Vector3::zeros(); n],
            q: vec![Quaternion::identity(); n],
        }
    }

    /// Stores the rates at stage state `st` with its evaluation `ev`.
    fn record(&mut self, ev: &Eval, st: &State) {
        for b in 0..self.v.len() {
            self.v[b] = st.v[b];
            self.a[b] = ev.acc[b];
            self.alpha[b] = ev.alpha[b];
            self.q[b] = quat_rate(&st.w[b], &st.p[b]);
        }
    }
}

/// Buffers of [`rk4`].
#[derive(Debug, Clone, Default)]
pub(super) struct Rk4Scratch {
    /// State at the start of the step.
    start: State,
    /// Stage state.
    stage: State,
    /// Rates of the four stages.
    k: [StageRates; 4],
}

impl Rk4Scratch {
    pub fn new(n: usize) -> Self {
        Rk4Scratch {
            start: State::with_len(n),
            stage: State::with_len(n),
            k: [
                StageRates::new(n),
                StageRates::new(n),
                StageRates::new(n),
                StageRates::new(n),
            ],
        }
    }
}

/// `½ (0, ω) ⊗ p`
fn quat_rate(w: &Vector3<f64>, p: &UnitQuaternion<f64>) -> Quaternion<f64> {
    Quaternion::from_imag(*w) * p.into_inner() * 0.5
}

/// `k₁ + 2 (k₂ + k₃) + k₄`
fn stage_sum<T: Copy + Add<Output = T> + Mul<f64, Output = T>>(k: [T; 4]) -> T {
    k[0] + (k[1] + k[2]) * 2.0 + k[3]
}

/// One step `t → t + h`; `ev` holds `u̇ₙ` on entry and the last stage's
/// evaluation on exit.
pub(super) fn rk4(f: Dynamics, st: &mut State, ev: &mut Eval, sc: &mut Rk4Scratch, t: f64, h: f64) {
    let n = f.bodies();
    sc.start.copy_from(st);
    sc.k[0].record(ev, st);
    let coef = [0.5, 0.5, 1.0];
    for k in 1..4 {
        let c = coef[k - 1] * h;
        let (start, prev) = (&sc.start, &sc.k[k - 1]);
        for b in 0..n {
            sc.stage.x[b] = start.x[b] + prev.v[b] * c;
            sc.stage.v[b] = start.v[b] + prev.a[b] * c;
            sc.stage.w[b] = start.w[b] + prev.alpha[b] * c;
            sc.stage.p[b] = UnitQuaternion::new_normalize(start.p[b].into_inner() + prev.q[b] * c);
        }
        f.evaluate(&sc.stage, t + c, ev);
        sc.k[k].record(ev, &sc.stage);
    }
    let w6 = h / 6.0;
    let (start, k) = (&sc.start, &sc.k);
    for b in 0..n {
        st.x[b] = start.x[b] + stage_sum([k[0].v[b], k[1].v[b], k[2].v[b], k[3].v[b]]) * w6;
        st.v[b] = start.v[b] + stage_sum([k[0].a[b], k[1].a[b], k[2].a[b], k[3].a[b]]) * w6;
        st.w[b] = start.w[b]
            + stage_sum([k[0].alpha[b], k[1].alpha[b], k[2].alpha[b], k[3].alpha[b]]) * w6;
        let dq = stage_sum([k[0].q[b], k[1].q[b], k[2].q[b], k[3].q[b]]) * w6;
        st.p[b] = UnitQuaternion::new_normalize(start.p[b].into_inner() + dq);
    }
}
