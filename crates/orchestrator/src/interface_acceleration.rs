//! How scheme `implicit` makes the next run's interface wrench of a
//! coupling interval from the runs before it (`coupling.implicit.acceleration`).
//!
//! The interface quantity x is the wrench the multibody side is given,
//! stacked over the dynamic bodies: (F, τ) each [N, N·m]. It is the one
//! accelerated because in the serial order it is the lagged one: the DEM
//! side already receives the pose of the same interval, so only the
//! wrench has to be iterated to agree; it is also six numbers per body,
//! where a pose mixes a position and a unit quaternion. A run given xⁱ
//! returns x̃ⁱ = H(xⁱ) from the DEM side, residual rⁱ = x̃ⁱ − xⁱ:
//!
//! * `constant`: xⁱ⁺¹ = xⁱ + ω rⁱ.
//! * `aitken`: the same with ωⁱ = −ωⁱ⁻¹ (rⁱ⁻¹ · (rⁱ − rⁱ⁻¹)) / ‖rⁱ − rⁱ⁻¹‖²,
//!   ω⁰ = `relaxation` in each interval (Küttler and Wall, 2008).
//! * `iqn_ils`: [`crate::iqn_ils`].

use cosim_scene::{Acceleration, ImplicitCoupling};

use crate::iqn_ils::IqnIls;

/// The acceleration of one run, with its history.
#[derive(Clone, Debug)]
pub enum InterfaceAcceleration {
    Constant {
        relaxation: f64,
    },
    Aitken {
        initial: f64,
        /// ω and residual of the last update of this interval.
        last: Option<(f64, Vec<f64>)>,
    },
    IqnIls(IqnIls),
}

impl InterfaceAcceleration {
    pub fn new(settings: &ImplicitCoupling) -> Self {
        match settings.acceleration {
            Acceleration::Constant => Self::Constant {
                relaxation: settings.relaxation,
            },
            Acceleration::Aitken => Self::Aitken {
                initial: settings.relaxation,
                last: None,
            },
            Acceleration::IqnIls => Self::IqnIls(IqnIls::new(
                settings.relaxation,
                settings.reuse_intervals as usize,
            )),
        }
    }

    /// The next input of this interval after a run given `x` that returned
    /// `x_tilde`.
    pub fn next(&mut self, x: &[f64], x_tilde: &[f64]) -> Vec<f64> {
        let r: Vec<f64> = x_tilde.iter().zip(x).map(|(h, x)| h - x).collect();
        let relax =
            |omega: f64| -> Vec<f64> { x.iter().zip(&r).map(|(x, r)| x + omega * r).collect() };
        match self {
            Self::Constant { relaxation } => relax(*relaxation),
            Self::Aitken { initial, last } => {
                let omega = match last.as_ref() {
                    None => *initial,
                    Some((omega_last, r_last)) => {
                        let (mut num, mut den) = (0.0, 0.0);
                        for (r, rl) in r.iter().zip(r_last) {
                            let d = r - rl;
                            num += rl * d;
                            den += d * d;
                        }
                        if den > 0.0 {
                            -omega_last * num / den
                        } else {
                            *omega_last
                        }
                    }
                };
                let next = relax(omega);
                *last = Some((omega, r));
                next
            }
            Self::IqnIls(iqn) => iqn.next(x, x_tilde),
        }
    }

    /// The interval is done (converged or out of runs).
    pub fn end_interval(&mut self) {
        match self {
            Self::Constant { .. } => {}
            Self::Aitken { last, .. } => *last = None,
            Self::IqnIls(iqn) => iqn.end_interval(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(acceleration: Acceleration) -> ImplicitCoupling {
        ImplicitCoupling {
            acceleration,
            relaxation: 0.5,
            ..Default::default()
        }
    }

    /// Runs to |r| ≤ 1e-10 of the scalar map H(x) = 3 − 2x (fixed point 1;
    /// plain iteration diverges).
    fn runs(acceleration: Acceleration) -> usize {
        let mut acc = InterfaceAcceleration::new(&settings(acceleration));
        let mut x = vec![0.0];
        for run in 1..200 {
            let h: Vec<f64> = vec![3.0 - 2.0 * x[0]];
            if (h[0] - x[0]).abs() <= 1e-10 {
                return run;
            }
            x = acc.next(&x, &h);
        }
        usize::MAX
    }

    #[test]
    fn aitken_and_iqn_ils_solve_a_linear_map_that_constant_relaxation_crawls_on() {
        let constant = runs(Acceleration::Constant);
        let aitken = runs(Acceleration::Aitken);
        let iqn = runs(Acceleration::IqnIls);
        // ω = 0.5 makes H's error factor 1 − 1.5 = −0.5: one bit per run.
        assert!((30..=40).contains(&constant), "constant: {constant}");
        assert!(aitken <= 3, "aitken: {aitken}");
        assert!(iqn <= 3, "iqn-ils: {iqn}");
    }

    #[test]
    fn aitken_starts_each_interval_at_the_initial_factor() {
        let mut acc = InterfaceAcceleration::new(&settings(Acceleration::Aitken));
        acc.next(&[0.0], &[3.0]);
        acc.next(&[1.5], &[0.0]);
        acc.end_interval();
        assert_eq!(acc.next(&[0.0], &[2.0]), vec![1.0]);
    }
}
