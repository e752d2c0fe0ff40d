//! Four f64 lanes in one AVX register ([`F4`]) and 3-vectors of them
//! ([`V4`]), for kernels that evaluate four contacts per instruction.
//!
//! Every operation rounds exactly as its scalar `f64` counterpart (IEEE add,
//! sub, mul, div and sqrt; no FMA), and [`V4::dot`] and [`V4::cross`] use
//! nalgebra's association order, so a lane holds bitwise the value the
//! scalar code computes. Comparisons are ordered (false when a lane is NaN),
//! like Rust's `<`, `<=`, `>`, `==` on `f64`.
//!
//! The methods are `#[inline(always)]` and meant to be called only from
//! functions compiled with `#[target_feature(enable = "avx")]` on a CPU
//! that has AVX (the callers check); they are then inlined to single
//! instructions.

#![cfg(target_arch = "x86_64")]

use std::arch::x86_64::*;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// Four f64 lanes.
#[derive(Clone, Copy)]
pub struct F4(__m256d);

/// Lane mask from a comparison (all bits set where true).
#[derive(Clone, Copy)]
pub struct M4(__m256d);

impl F4 {
    /// All lanes `x`.
    #[inline(always)]
    pub fn splat(x: f64) -> F4 {
        unsafe { F4(_mm256_set1_pd(x)) }
    }
    /// All lanes +0.
    #[inline(always)]
    pub fn zero() -> F4 {
        unsafe { F4(_mm256_setzero_pd()) }
    }
    /// Loads four lanes from `p[0..4]`.
    ///
    /// # Safety
    /// `p` is valid for reading four f64 and 32-byte aligned.
    #[inline(always)]
    pub unsafe fn load(p: *const f64) -> F4 {
        F4(_mm256_load_pd(p))
    }
    /// Stores the lanes to `p[0..4]`.
    ///
    /// # Safety
    /// `p` is valid for writing four f64 and 32-byte aligned.
    #[inline(always)]
    pub unsafe fn store(self, p: *mut f64) {
        _mm256_store_pd(p, self.0)
    }
    /// √x per lane.
    #[inline(always)]
    pub fn sqrt(self) -> F4 {
        unsafe { F4(_mm256_sqrt_pd(self.0)) }
    }
    /// |x| per lane.
    #[inline(always)]
    pub fn abs(self) -> F4 {
        unsafe { F4(_mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0)) }
    }
    /// `f64::max(self, 0.0)` per lane (0 for a NaN lane).
    #[inline(always)]
    pub fn max_zero(self) -> F4 {
        // maxpd returns its second operand when either is NaN.
        unsafe { F4(_mm256_max_pd(self.0, _mm256_setzero_pd())) }
    }
    /// self < b.
    #[inline(always)]
    pub fn lt(self, b: F4) -> M4 {
        unsafe { M4(_mm256_cmp_pd::<_CMP_LT_OQ>(self.0, b.0)) }
    }
    /// self <= b.
    #[inline(always)]
    pub fn le(self, b: F4) -> M4 {
        unsafe { M4(_mm256_cmp_pd::<_CMP_LE_OQ>(self.0, b.0)) }
    }
    /// self > b.
    #[inline(always)]
    pub fn gt(self, b: F4) -> M4 {
        unsafe { M4(_mm256_cmp_pd::<_CMP_GT_OQ>(self.0, b.0)) }
    }
    /// self == b.
    #[inline(always)]
    pub fn eq(self, b: F4) -> M4 {
        unsafe { M4(_mm256_cmp_pd::<_CMP_EQ_OQ>(self.0, b.0)) }
    }
}

impl M4 {
    /// Per lane: `a` where the mask is set, else `b`.
    #[inline(always)]
    pub fn select(self, a: F4, b: F4) -> F4 {
        unsafe { F4(_mm256_blendv_pd(b.0, a.0, self.0)) }
    }
    /// Bit l set when lane l is set.
    #[inline(always)]
    pub fn bits(self) -> u32 {
        unsafe { _mm256_movemask_pd(self.0) as u32 }
    }
}

macro_rules! binop {
    ($tr:ident, $f:ident, $intr:ident) => {
        impl $tr for F4 {
            type Output = F4;
            #[inline(always)]
            fn $f(self, b: F4) -> F4 {
                unsafe { F4($intr(self.0, b.0)) }
            }
        }
    };
}
binop!(Add, add, _mm256_add_pd);
binop!(Sub, sub, _mm256_sub_pd);
binop!(Mul, mul, _mm256_mul_pd);
binop!(Div, div, _mm256_div_pd);

impl Neg for F4 {
    type Output = F4;
    #[inline(always)]
    fn neg(self) -> F4 {
        unsafe { F4(_mm256_xor_pd(_mm256_set1_pd(-0.0), self.0)) }
    }
}

/// Four 3-vectors, one per lane.
#[derive(Clone, Copy)]
pub struct V4 {
    /// x components.
    pub x: F4,
    /// y components.
    pub y: F4,
    /// z components.
    pub z: F4,
}

impl V4 {
    /// The zero vector in every lane.
    #[inline(always)]
    pub fn zero() -> V4 {
        V4 {
            x: F4::zero(),
            y: F4::zero(),
            z: F4::zero(),
        }
    }
    /// Loads lanes from three component arrays at the same offset.
    ///
    /// # Safety
    /// As [`F4::load`] for each of `c[0..3]` at `at`.
    #[inline(always)]
    pub unsafe fn load<const B: usize>(c: &[[f64; B]; 3], at: usize) -> V4 {
        V4 {
            x: F4::load(c[0].as_ptr().add(at)),
            y: F4::load(c[1].as_ptr().add(at)),
            z: F4::load(c[2].as_ptr().add(at)),
        }
    }
    /// Stores lanes to three component arrays at the same offset.
    ///
    /// # Safety
    /// As [`F4::store`] for each of `c[0..3]` at `at`.
    #[inline(always)]
    pub unsafe fn store<const B: usize>(self, c: &mut [[f64; B]; 3], at: usize) {
        self.x.store(c[0].as_mut_ptr().add(at));
        self.y.store(c[1].as_mut_ptr().add(at));
        self.z.store(c[2].as_mut_ptr().add(at));
    }
    /// self · b = (x·x + y·y) + z·z, as nalgebra sums it.
    #[inline(always)]
    pub fn dot(self, b: V4) -> F4 {
        self.x * b.x + self.y * b.y + self.z * b.z
    }
    /// |self|².
    #[inline(always)]
    pub fn norm_squared(self) -> F4 {
        self.dot(self)
    }
    /// self × b, as nalgebra forms it.
    #[inline(always)]
    pub fn cross(self, b: V4) -> V4 {
        V4 {
            x: self.y * b.z - self.z * b.y,
            y: self.z * b.x - self.x * b.z,
            z: self.x * b.y - self.y * b.x,
        }
    }
    /// self · s per component.
    #[inline(always)]
    pub fn scale(self, s: F4) -> V4 {
        V4 {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
    /// self / s per component.
    #[inline(always)]
    pub fn div(self, s: F4) -> V4 {
        V4 {
            x: self.x / s,
            y: self.y / s,
            z: self.z / s,
        }
    }
}

impl M4 {
    /// Per lane: vector `a` where the mask is set, else `b`.
    #[inline(always)]
    pub fn select_v(self, a: V4, b: V4) -> V4 {
        V4 {
            x: self.select(a.x, b.x),
            y: self.select(a.y, b.y),
            z: self.select(a.z, b.z),
        }
    }
}

impl Add for V4 {
    type Output = V4;
    #[inline(always)]
    fn add(self, b: V4) -> V4 {
        V4 {
            x: self.x + b.x,
            y: self.y + b.y,
            z: self.z + b.z,
        }
    }
}

impl Sub for V4 {
    type Output = V4;
    #[inline(always)]
    fn sub(self, b: V4) -> V4 {
        V4 {
            x: self.x - b.x,
            y: self.y - b.y,
            z: self.z - b.z,
        }
    }
}

impl Neg for V4 {
    type Output = V4;
    #[inline(always)]
    fn neg(self) -> V4 {
        V4 {
            x: -self.x,
            y: -self.y,
            z: -self.z,
        }
    }
}
