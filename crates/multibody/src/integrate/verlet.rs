//! Velocity-Verlet-like explicit scheme (second order, 2 evaluations/step):
//! `u½ = uₙ + ½h u̇ₙ`, `qₙ₊₁ = qₙ ⊕ h u½`, `u* = uₙ + h u̇ₙ`,
//! `uₙ₊₁ = u½ + ½h u̇(qₙ₊₁, u*)`.

use crate::body::{rotate_world, State};
use crate::dynamics::{Dynamics, Eval};

/// Buffers of [`verlet`].
#[derive(Debug, Clone, Default)]
pub(super) struct VerletScratch {
    /// Stage state `(qₙ₊₁, u*)`.
    stage: State,
}

impl VerletScratch {
    pub fn new(n: usize) -> Self {
        VerletScratch {
            stage: State::with_len(n),
        }
    }
}

/// One step `t → t + h`; `ev` holds `u̇ₙ` on entry and `u̇(qₙ₊₁, u*)` on exit.
pub(super) fn verlet(
    f: Dynamics,
    st: &mut State,
    ev: &mut Eval,
    sc: &mut VerletScratch,
    t: f64,
    h: f64,
) {
    let n = f.bodies();
    let stage = &mut sc.stage;
    stage.copy_from(st);
    for b in 0..n {
        let (a, al) = (ev.acc[b], ev.alpha[b]);
        let vh = st.v[b] + a * (0.5 * h);
        let wh = st.w[b] + al * (0.5 * h);
        st.x[b] += vh * h;
        st.p[b] = rotate_world(&st.p[b], &(wh * h));
        stage.x[b] = st.x[b];
        stage.p[b] = st.p[b];
        stage.v[b] = st.v[b] + a * h;
        stage.w[b] = st.w[b] + al * h;
        st.v[b] = vh;
        st.w[b] = wh;
    }
    f.evaluate(stage, t + h, ev);
    for b in 0..n {
        st.v[b] += ev.acc[b] * (0.5 * h);
        st.w[b] += ev.alpha[b] * (0.5 * h);
    }
}
