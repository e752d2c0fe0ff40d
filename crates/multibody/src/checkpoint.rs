//! The exact state of a [`System`] between two `advance` calls, for restarts
//! that continue bitwise as if never stopped.
//!
//! `advance` re-evaluates accelerations, energies and powers from the body
//! state at its start, so what carries over is: the centre-of-mass state,
//! the time, the external wrenches, the cumulative energy audit, and the
//! generalized-α algorithmic acceleration aₙ (with whether it is set; the
//! explicit integrators carry nothing). Orientations are stored as the four
//! quaternion components, not renormalised, so they come back bit for bit.
//! An external wrench's Jacobian ([`crate::WrenchJacobian`]) is not part of
//! it: a caller that uses one sets it again before the next `advance`.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::energy::EnergyAudit;
use crate::system::System;

/// Everything [`System::advance`] reads that earlier steps wrote.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SystemState {
    /// Simulated time \[s\].
    pub time: f64,
    /// Centre-of-mass positions \[m\].
    pub x: Vec<[f64; 3]>,
    /// Orientations (w, x, y, z), body → world.
    pub p: Vec<[f64; 4]>,
    /// Centre-of-mass velocities [m/s].
    pub v: Vec<[f64; 3]>,
    /// Angular velocities, world [rad/s].
    pub w: Vec<[f64; 3]>,
    /// External forces \[N\] and torques [N·m] about the reference points.
    pub external_force: Vec<[f64; 3]>,
    pub external_torque: Vec<[f64; 3]>,
    pub energy: EnergyAudit,
    /// Generalized-α aₙ (6 per body) and whether it holds a value.
    pub alpha_acceleration: Vec<f64>,
    pub alpha_acceleration_valid: bool,
}

fn arrs(v: &[Vector3<f64>]) -> Vec<[f64; 3]> {
    v.iter().map(|a| [a.x, a.y, a.z]).collect()
}

fn copy_into(dst: &mut [Vector3<f64>], src: &[[f64; 3]]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d = Vector3::from(*s);
    }
}

impl SystemState {
    /// The first value no run can have saved: a non-finite number, or an
    /// orientation that is not a unit quaternion (to 1e-9 in its squared
    /// norm; a saved one is unit to rounding).
    fn first_unsound(&self) -> Option<String> {
        let vectors = [
            ("x", &self.x),
            ("v", &self.v),
            ("w", &self.w),
            ("external_force", &self.external_force),
            ("external_torque", &self.external_torque),
        ];
        for (name, list) in vectors {
            if let Some(i) = list.iter().position(|a| !a.iter().all(|x| x.is_finite())) {
                return Some(format!("{name}[{i}] = {:?} is not finite", list[i]));
            }
        }
        let off_unit = |q: &[f64; 4]| (q.iter().map(|x| x * x).sum::<f64>() - 1.0).abs();
        if let Some(i) = self.p.iter().position(|q| {
            let e = off_unit(q);
            e.is_nan() || e > 1e-9
        }) {
            return Some(format!("p[{i}] = {:?} is not a unit quaternion", self.p[i]));
        }
        if let Some(i) = self.alpha_acceleration.iter().position(|x| !x.is_finite()) {
            return Some(format!(
                "alpha_acceleration[{i}] = {} is not finite",
                self.alpha_acceleration[i]
            ));
        }
        (!self.time.is_finite()).then(|| format!("time = {} is not finite", self.time))
    }
}

impl System {
    /// The system's exact state (reads only).
    pub fn save_state(&self) -> SystemState {
        let st = &self.state;
        SystemState {
            time: self.time,
            x: arrs(&st.x),
            p: st
                .p
                .iter()
                .map(|q| {
                    let q = q.quaternion();
                    [q.w, q.i, q.j, q.k]
                })
                .collect(),
            v: arrs(&st.v),
            w: arrs(&st.w),
            external_force: arrs(&self.ext.f),
            external_torque: arrs(&self.ext.t),
            energy: self.energy,
            alpha_acceleration: self.scratch.alpha.a_alg.clone(),
            alpha_acceleration_valid: self.scratch.alpha.a_valid,
        }
    }

    /// Puts `s` into a system built from the same model (same bodies, in
    /// the same order). Nothing is reallocated.
    pub fn restore_state(&mut self, s: &SystemState) -> Result<(), String> {
        let n = self.model.bodies.len();
        let lens = [
            s.x.len(),
            s.p.len(),
            s.v.len(),
            s.w.len(),
            s.external_force.len(),
            s.external_torque.len(),
        ];
        if lens.iter().any(|&l| l != n)
            || s.alpha_acceleration.len() != self.scratch.alpha.a_alg.len()
        {
            return Err(format!(
                "saved multibody state does not fit this model of {n} bodies"
            ));
        }
        if let Some(what) = s.first_unsound() {
            return Err(format!("saved multibody state is unsound: {what}"));
        }
        let st = &mut self.state;
        copy_into(&mut st.x, &s.x);
        copy_into(&mut st.v, &s.v);
        copy_into(&mut st.w, &s.w);
        for (d, q) in st.p.iter_mut().zip(&s.p) {
            *d = UnitQuaternion::new_unchecked(Quaternion::new(q[0], q[1], q[2], q[3]));
        }
        copy_into(&mut self.ext.f, &s.external_force);
        copy_into(&mut self.ext.t, &s.external_torque);
        self.time = s.time;
        self.energy = s.energy;
        self.scratch
            .alpha
            .a_alg
            .copy_from_slice(&s.alpha_acceleration);
        self.scratch.alpha.a_valid = s.alpha_acceleration_valid;
        self.refresh();
        Ok(())
    }
}
