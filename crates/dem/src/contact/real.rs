//! The numbers a contact law is written in: [`Real`] is implemented by
//! `f64` (one contact, the scalar kernel) and by the AVX lane type
//! `simd::F` (4W contacts, the lane kernel), with [`Vector`] its 3-vectors
//! (nalgebra's `Vector3<f64>` and `simd::V`), so one generic function
//! gives both kernels their formula.
//!
//! Every operation rounds as IEEE `f64` (add, sub, mul, div, sqrt; no FMA)
//! and vectors sum as nalgebra does, so a lane holds bitwise the value the
//! scalar evaluation computes. A branch is a [`Select`]: the scalar runs
//! only the branch taken, the lanes run both and keep each lane's one.

use nalgebra::Vector3;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// `choose!(m, a, b)`: `a` where `m` holds, else `b`, by [`Select`]. The
/// branches become `#[inline(always)]` closures, so that in the lane kernel
/// they are inlined into the AVX function like the lane operations they
/// hold (a closure that stayed a call would run the AVX intrinsics as
/// calls, outside the kernel's target features).
macro_rules! choose {
    ($m:expr, $a:expr, $b:expr $(,)?) => {
        $crate::contact::Select::select(
            $m,
            #[inline(always)]
            || $a,
            #[inline(always)]
            || $b,
        )
    };
}
pub(crate) use choose;

/// A real number, or a set of lanes of them, with IEEE `f64` rounding.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Select<Self::Mask>
{
    /// The truth value of a comparison (per lane).
    type Mask: Copy;
    /// A 3-vector of these numbers.
    type Vec: Vector<Self>;
    /// The constant `x` (in every lane).
    fn splat(x: f64) -> Self;
    /// √x (per lane).
    fn sqrt(self) -> Self;
    /// |x| (per lane).
    fn abs(self) -> Self;
    /// `f64::max(self, 0.0)` (per lane; 0 for NaN).
    fn max_zero(self) -> Self;
    /// `self < b` (per lane; false for NaN).
    fn lt(self, b: Self) -> Self::Mask;
    /// `self <= b` (per lane; false for NaN).
    fn le(self, b: Self) -> Self::Mask;
    /// `self > b` (per lane; false for NaN).
    fn gt(self, b: Self) -> Self::Mask;
    /// `self == b` (per lane; false for NaN).
    fn eq(self, b: Self) -> Self::Mask;
}

/// A 3-vector of [`Real`] `T` (one vector, or one per lane).
pub trait Vector<T: Real>:
    Copy + Add<Output = Self> + Sub<Output = Self> + Neg<Output = Self> + Select<T::Mask>
{
    /// The zero vector.
    fn zero() -> Self;
    /// self · b, summed (x·x + y·y) + z·z as nalgebra does.
    fn dot(self, b: Self) -> T;
    /// |self|².
    fn norm_squared(self) -> T;
    /// self · s per component.
    fn scale(self, s: T) -> Self;
    /// self / s per component.
    fn div(self, s: T) -> Self;
}

/// A value chosen by a condition.
pub trait Select<M>: Sized {
    /// `a()` where `m` holds, else `b()`. The scalar evaluates only the
    /// branch taken; lanes evaluate both (the unused values may be NaN or
    /// infinite; they are discarded).
    fn select(m: M, a: impl FnOnce() -> Self, b: impl FnOnce() -> Self) -> Self;
}

/// A plain `if`: only the branch taken is evaluated.
impl<T> Select<bool> for T {
    #[inline(always)]
    fn select(m: bool, a: impl FnOnce() -> Self, b: impl FnOnce() -> Self) -> Self {
        if m {
            a()
        } else {
            b()
        }
    }
}

impl Real for f64 {
    type Mask = bool;
    type Vec = Vector3<f64>;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn max_zero(self) -> Self {
        self.max(0.0)
    }
    #[inline(always)]
    fn lt(self, b: Self) -> bool {
        self < b
    }
    #[inline(always)]
    fn le(self, b: Self) -> bool {
        self <= b
    }
    #[inline(always)]
    fn gt(self, b: Self) -> bool {
        self > b
    }
    #[inline(always)]
    fn eq(self, b: Self) -> bool {
        self == b
    }
}

impl Vector<f64> for Vector3<f64> {
    #[inline(always)]
    fn zero() -> Self {
        Vector3::zeros()
    }
    #[inline(always)]
    fn dot(self, b: Self) -> f64 {
        Vector3::dot(&self, &b)
    }
    #[inline(always)]
    fn norm_squared(self) -> f64 {
        Vector3::norm_squared(&self)
    }
    #[inline(always)]
    fn scale(self, s: f64) -> Self {
        self * s
    }
    #[inline(always)]
    fn div(self, s: f64) -> Self {
        self / s
    }
}
