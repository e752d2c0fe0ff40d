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
use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub};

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
    /// Four values `p[o[l]]`.
    ///
    /// # Safety
    /// `p.add(o[l])` is valid for reading an f64 for every lane l.
    #[inline(always)]
    pub unsafe fn gather(p: *const f64, o: [usize; 4]) -> F4 {
        let lo = _mm_loadh_pd(_mm_load_sd(p.add(o[0])), p.add(o[1]));
        let hi = _mm_loadh_pd(_mm_load_sd(p.add(o[2])), p.add(o[3]));
        F4(_mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(lo), hi))
    }
    /// Loads `p[0..3]` into lanes 0–2 (lane 3 is 0).
    ///
    /// # Safety
    /// `p` is valid for reading three f64.
    #[inline(always)]
    pub unsafe fn load3(p: *const f64) -> F4 {
        let hi = _mm_load_sd(p.add(2));
        F4(_mm256_insertf128_pd::<1>(
            _mm256_castpd128_pd256(_mm_loadu_pd(p)),
            hi,
        ))
    }
    /// Stores lanes 0–2 to `p[0..3]`.
    ///
    /// # Safety
    /// `p` is valid for writing three f64.
    #[inline(always)]
    pub unsafe fn store3(self, p: *mut f64) {
        _mm_storeu_pd(p, _mm256_castpd256_pd128(self.0));
        _mm_store_sd(p.add(2), _mm256_extractf128_pd::<1>(self.0));
    }
    /// Mask set in lane l where bit l of `bits` is (`bits` < 16).
    #[inline(always)]
    pub fn lane_mask(bits: u32) -> M4 {
        /// Lane l all ones where bit l of the index is set.
        static MASKS: [[u64; 4]; 16] = {
            let mut m = [[0; 4]; 16];
            let mut b = 0;
            while b < 16 {
                let mut l = 0;
                while l < 4 {
                    if (b >> l) & 1 != 0 {
                        m[b][l] = u64::MAX;
                    }
                    l += 1;
                }
                b += 1;
            }
            m
        };
        unsafe {
            M4(_mm256_loadu_pd(
                MASKS[bits as usize & 15].as_ptr() as *const f64
            ))
        }
    }
    /// `f64::max(self, b)` per lane for lanes that are not NaN.
    #[inline(always)]
    pub fn max(self, b: F4) -> F4 {
        unsafe { F4(_mm256_max_pd(self.0, b.0)) }
    }
    /// `f64::min(self, b)` per lane for lanes that are not NaN.
    #[inline(always)]
    pub fn min(self, b: F4) -> F4 {
        unsafe { F4(_mm256_min_pd(self.0, b.0)) }
    }
    /// Largest lane (lanes not NaN).
    #[inline(always)]
    pub fn max_lane(self) -> f64 {
        unsafe {
            let m = _mm_max_pd(
                _mm256_castpd256_pd128(self.0),
                _mm256_extractf128_pd::<1>(self.0),
            );
            _mm_cvtsd_f64(_mm_max_sd(m, _mm_unpackhi_pd(m, m)))
        }
    }
    /// The lanes as an array.
    #[inline(always)]
    pub fn to_array(self) -> [f64; 4] {
        unsafe { std::mem::transmute(self.0) }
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
    /// All lanes set where `b`, else none.
    #[inline(always)]
    pub fn splat(b: bool) -> M4 {
        unsafe { M4(_mm256_castsi256_pd(_mm256_set1_epi64x(-(b as i64)))) }
    }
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

impl AddAssign for F4 {
    #[inline(always)]
    fn add_assign(&mut self, b: F4) {
        *self = *self + b;
    }
}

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
    /// (x, x, x) in every lane.
    #[inline(always)]
    pub fn splat(x: f64) -> V4 {
        V4 {
            x: F4::splat(x),
            y: F4::splat(x),
            z: F4::splat(x),
        }
    }
    /// The zero vector in every lane.
    #[inline(always)]
    pub fn zero() -> V4 {
        V4 {
            x: F4::zero(),
            y: F4::zero(),
            z: F4::zero(),
        }
    }
    /// The 3-vectors at `p[3 o[l]..3 o[l] + 3]` (an array of `[f64; 3]`).
    ///
    /// # Safety
    /// Those elements are valid for reading.
    #[inline(always)]
    pub unsafe fn gather(p: *const f64, o: [usize; 4]) -> V4 {
        let at = |l: usize| p.add(3 * o[l]);
        let xy = |a: usize, b: usize| {
            _mm256_insertf128_pd::<1>(
                _mm256_castpd128_pd256(_mm_loadu_pd(at(a))),
                _mm_loadu_pd(at(b)),
            )
        };
        // (x0 y0 x2 y2) and (x1 y1 x3 y3).
        let (a, b) = (xy(0, 2), xy(1, 3));
        V4 {
            x: F4(_mm256_unpacklo_pd(a, b)),
            y: F4(_mm256_unpackhi_pd(a, b)),
            z: F4::gather(p.add(2), [3 * o[0], 3 * o[1], 3 * o[2], 3 * o[3]]),
        }
    }
    /// Stores lane l to `p[3 o[l]..3 o[l] + 3]`, lanes in order.
    ///
    /// # Safety
    /// Those elements are valid for writing.
    #[inline(always)]
    pub unsafe fn scatter(self, p: *mut f64, o: [usize; 4]) {
        let l = self.lanes();
        for (v, &o) in l.iter().zip(&o) {
            v.store3(p.add(3 * o));
        }
    }
    /// Lane l as (x, y, z, 0), for l = 0..4.
    #[inline(always)]
    pub fn lanes(self) -> [F4; 4] {
        unsafe {
            let (x, y, z, o) = (self.x.0, self.y.0, self.z.0, _mm256_setzero_pd());
            let (xy02, xy13) = (_mm256_unpacklo_pd(x, y), _mm256_unpackhi_pd(x, y));
            let (z02, z13) = (_mm256_unpacklo_pd(z, o), _mm256_unpackhi_pd(z, o));
            [
                F4(_mm256_permute2f128_pd::<0x20>(xy02, z02)),
                F4(_mm256_permute2f128_pd::<0x20>(xy13, z13)),
                F4(_mm256_permute2f128_pd::<0x31>(xy02, z02)),
                F4(_mm256_permute2f128_pd::<0x31>(xy13, z13)),
            ]
        }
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
