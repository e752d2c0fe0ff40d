//! Scalar functions of time `f(t)` with their first and second derivatives,
//! used by drivers (prescribed motion) and actuator forces.

use std::fmt;
use std::sync::Arc;

/// Value, first and second time derivative of a function at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FunctionValue {
    /// `f(t)`
    pub value: f64,
    /// `df/dt`
    pub rate: f64,
    /// `d²f/dt²`
    pub accel: f64,
}

/// Signature of a user-defined function: returns `(f, ḟ, f̈)` at `t` \[s\].
pub type CustomFn = dyn Fn(f64) -> FunctionValue + Send + Sync;

/// A scalar function of time.
#[derive(Clone)]
pub enum TimeFunction {
    /// `f(t) = c`
    Constant(f64),
    /// `f(t) = Σ c_k t^k` (coefficients in increasing power).
    Polynomial(Vec<f64>),
    /// `f(t) = offset + amplitude · sin(ω t + phase)`, ω in rad/s.
    Harmonic {
        /// amplitude
        amplitude: f64,
        /// angular frequency ω [rad/s]
        omega: f64,
        /// phase \[rad\]
        phase: f64,
        /// constant offset
        offset: f64,
    },
    /// Any closure returning value and derivatives; must be smooth enough for
    /// the chosen integrator.
    Custom(Arc<CustomFn>),
}

impl fmt::Debug for TimeFunction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TimeFunction::Constant(c) => write!(f, "Constant({c})"),
            TimeFunction::Polynomial(c) => write!(f, "Polynomial({c:?})"),
            TimeFunction::Harmonic {
                amplitude,
                omega,
                phase,
                offset,
            } => write!(
                f,
                "Harmonic {{ amplitude: {amplitude}, omega: {omega}, phase: {phase}, offset: {offset} }}"
            ),
            TimeFunction::Custom(_) => write!(f, "Custom(..)"),
        }
    }
}

impl Default for TimeFunction {
    fn default() -> Self {
        TimeFunction::Constant(0.0)
    }
}

impl TimeFunction {
    /// Linear ramp `f(t) = f0 + rate · t`.
    pub fn linear(f0: f64, rate: f64) -> Self {
        TimeFunction::Polynomial(vec![f0, rate])
    }

    /// Evaluates `f`, `ḟ`, `f̈` at time `t` \[s\]. Allocation free.
    pub fn eval(&self, t: f64) -> FunctionValue {
        match self {
            TimeFunction::Constant(c) => FunctionValue {
                value: *c,
                rate: 0.0,
                accel: 0.0,
            },
            TimeFunction::Polynomial(c) => {
                let (mut v, mut d, mut dd) = (0.0, 0.0, 0.0);
                for &ck in c.iter().rev() {
                    dd = dd * t + 2.0 * d;
                    d = d * t + v;
                    v = v * t + ck;
                }
                FunctionValue {
                    value: v,
                    rate: d,
                    accel: dd,
                }
            }
            TimeFunction::Harmonic {
                amplitude,
                omega,
                phase,
                offset,
            } => {
                let arg = omega * t + phase;
                FunctionValue {
                    value: offset + amplitude * arg.sin(),
                    rate: amplitude * omega * arg.cos(),
                    accel: -amplitude * omega * omega * arg.sin(),
                }
            }
            TimeFunction::Custom(f) => f(t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polynomial_derivatives_match_closed_form() {
        let f = TimeFunction::Polynomial(vec![1.0, 2.0, 3.0, 4.0]);
        let t = 0.7;
        let r = f.eval(t);
        assert!((r.value - (1.0 + 2.0 * t + 3.0 * t * t + 4.0 * t * t * t)).abs() < 1e-14);
        assert!((r.rate - (2.0 + 6.0 * t + 12.0 * t * t)).abs() < 1e-14);
        assert!((r.accel - (6.0 + 24.0 * t)).abs() < 1e-13);
    }
}
