//! The numbers a contact law is written in: [`Real`] is implemented by
//! `f64` (one contact, the scalar kernel) and by the AVX lane type
//! `simd::F` (4W contacts, the lane kernel), so one generic function
//! gives both kernels their formula.
//!
//! Every operation rounds as IEEE `f64` (add, sub, mul, div, sqrt; no FMA),
//! so a lane holds bitwise the value the scalar evaluation computes.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// A real number, or a set of lanes of them, with IEEE `f64` rounding.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// The constant `x` (in every lane).
    fn splat(x: f64) -> Self;
    /// √x (per lane).
    fn sqrt(self) -> Self;
    /// `f64::max(self, 0.0)` (per lane; 0 for NaN).
    fn max_zero(self) -> Self;
}

impl Real for f64 {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn max_zero(self) -> Self {
        self.max(0.0)
    }
}
