//! f64 lanes in AVX registers: [`F<W>`] holds `W` registers of four lanes
//! each (4W lanes), [`V<W>`] 3-vectors of them and [`M<W>`] lane masks.
//! [`F4`], [`V4`] and [`M4`] are the one-register forms. Kernels use `W` > 1
//! to run independent contacts in interleaved instruction pairs, which
//! hides the latency of their long dependency chains (square root, then
//! division, then square root again).
//!
//! Every operation rounds exactly as its scalar `f64` counterpart (IEEE add,
//! sub, mul, div and sqrt; no FMA), and [`V::dot`] and [`V::cross`] use
//! nalgebra's association order, so a lane holds bitwise the value the
//! scalar code computes. Comparisons are ordered (false when a lane is NaN),
//! like Rust's `<`, `<=`, `>`, `==` on `f64`.
//!
//! The methods are `#[inline(always)]` and meant to be called only from
//! functions compiled with `#[target_feature(enable = "avx")]` on a CPU
//! that has AVX; they are then inlined to single instructions (one per
//! register). Those kernels take an [`Avx`] token, which only
//! [`Avx::detect`] makes, after the run-time check, so they cannot be
//! called on a CPU without AVX.

#![cfg(target_arch = "x86_64")]

use crate::contact::{Real, Select, Vector};
use std::arch::x86_64::*;
use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub};

/// Proof that the CPU runs AVX instructions: a value exists only where
/// [`Avx::detect`] found AVX, and every kernel compiled with
/// `#[target_feature(enable = "avx")]` takes one.
#[derive(Clone, Copy, Debug)]
pub struct Avx(());

impl Avx {
    /// The token where the CPU has AVX (checked at run time, cached by
    /// the standard library), else `None`.
    #[inline]
    pub fn detect() -> Option<Self> {
        std::arch::is_x86_feature_detected!("avx").then_some(Avx(()))
    }
}

/// 4W f64 lanes in `W` registers; lane 4g + l is lane l of register g.
#[derive(Clone, Copy)]
pub struct F<const W: usize>([__m256d; W]);

/// Lane mask from a comparison (all bits set where true).
#[derive(Clone, Copy)]
pub struct M<const W: usize>([__m256d; W]);

/// Four f64 lanes.
pub type F4 = F<1>;
/// Mask of four lanes.
pub type M4 = M<1>;
/// Four 3-vectors.
pub type V4 = V<1>;

/// Lane offsets of a gather or scatter: `o[g][l]` for lane 4g + l.
pub type Offsets<const W: usize> = [[usize; 4]; W];

/// `W` registers, register g from `f(g)`.
#[inline(always)]
fn each<const W: usize>(f: impl FnMut(usize) -> __m256d) -> [__m256d; W] {
    std::array::from_fn(f)
}

/// Four values `p[o[l]]` in one register.
///
/// # Safety
/// `p.add(o[l])` is valid for reading an f64 for every lane l.
#[inline(always)]
unsafe fn gather1(p: *const f64, o: [usize; 4]) -> __m256d {
    let lo = _mm_loadh_pd(_mm_load_sd(p.add(o[0])), p.add(o[1]));
    let hi = _mm_loadh_pd(_mm_load_sd(p.add(o[2])), p.add(o[3]));
    _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(lo), hi)
}

impl<const W: usize> F<W> {
    /// All lanes `x`.
    #[inline(always)]
    pub fn splat(x: f64) -> Self {
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests): lane values exist nowhere else.
        unsafe { F(each(|_| _mm256_set1_pd(x))) }
    }
    /// All lanes +0.
    #[inline(always)]
    pub fn zero() -> Self {
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests): lane values exist nowhere else.
        unsafe { F(each(|_| _mm256_setzero_pd())) }
    }
    /// √x per lane.
    #[inline(always)]
    pub fn sqrt(self) -> Self {
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests): lane values exist nowhere else.
        unsafe { F(each(|g| _mm256_sqrt_pd(self.0[g]))) }
    }
    /// |x| per lane.
    #[inline(always)]
    pub fn abs(self) -> Self {
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests): lane values exist nowhere else.
        unsafe { F(each(|g| _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0[g]))) }
    }
    /// Values `p[o[g][l]]`.
    ///
    /// # Safety
    /// `p.add(o[g][l])` is valid for reading an f64 for every lane.
    #[inline(always)]
    pub unsafe fn gather(p: *const f64, o: Offsets<W>) -> Self {
        F(each(|g| gather1(p, o[g])))
    }
    /// Mask set in lane k where bit k of `bits` is (`bits` < 2^(4W)).
    #[inline(always)]
    pub fn lane_mask(bits: u32) -> M<W> {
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
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests); the load reads a static table in
        // bounds (index < 16).
        unsafe {
            M(each(|g| {
                _mm256_loadu_pd(MASKS[(bits >> (4 * g)) as usize & 15].as_ptr() as *const f64)
            }))
        }
    }
    /// `f64::max(self, b)` per lane for lanes that are not NaN.
    #[inline(always)]
    pub fn max(self, b: Self) -> Self {
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests): lane values exist nowhere else.
        unsafe { F(each(|g| _mm256_max_pd(self.0[g], b.0[g]))) }
    }
    /// `f64::min(self, b)` per lane for lanes that are not NaN.
    #[inline(always)]
    pub fn min(self, b: Self) -> Self {
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests): lane values exist nowhere else.
        unsafe { F(each(|g| _mm256_min_pd(self.0[g], b.0[g]))) }
    }
    /// `f64::max(self, 0.0)` per lane (0 for a NaN lane).
    #[inline(always)]
    pub fn max_zero(self) -> Self {
        // maxpd returns its second operand when either is NaN.
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests): lane values exist nowhere else.
        unsafe { F(each(|g| _mm256_max_pd(self.0[g], _mm256_setzero_pd()))) }
    }
    /// Register g as a one-register value.
    #[inline(always)]
    pub fn part(self, g: usize) -> F4 {
        F([self.0[g]])
    }
    /// self < b.
    #[inline(always)]
    pub fn lt(self, b: Self) -> M<W> {
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests): lane values exist nowhere else.
        unsafe { M(each(|g| _mm256_cmp_pd::<_CMP_LT_OQ>(self.0[g], b.0[g]))) }
    }
    /// self <= b.
    #[inline(always)]
    pub fn le(self, b: Self) -> M<W> {
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests): lane values exist nowhere else.
        unsafe { M(each(|g| _mm256_cmp_pd::<_CMP_LE_OQ>(self.0[g], b.0[g]))) }
    }
    /// self > b.
    #[inline(always)]
    pub fn gt(self, b: Self) -> M<W> {
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests): lane values exist nowhere else.
        unsafe { M(each(|g| _mm256_cmp_pd::<_CMP_GT_OQ>(self.0[g], b.0[g]))) }
    }
    /// self == b.
    #[inline(always)]
    pub fn eq(self, b: Self) -> M<W> {
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests): lane values exist nowhere else.
        unsafe { M(each(|g| _mm256_cmp_pd::<_CMP_EQ_OQ>(self.0[g], b.0[g]))) }
    }
}

impl F4 {
    /// Four values `p[o[l]]`.
    ///
    /// # Safety
    /// `p.add(o[l])` is valid for reading an f64 for every lane l.
    #[inline(always)]
    pub unsafe fn gather4(p: *const f64, o: [usize; 4]) -> F4 {
        F([gather1(p, o)])
    }
    /// Loads `p[0..4]` (one unaligned load).
    ///
    /// # Safety
    /// `p` is valid for reading four f64.
    #[inline(always)]
    pub unsafe fn load4(p: *const f64) -> F4 {
        F([_mm256_loadu_pd(p)])
    }
    /// Loads `p[0..3]` into lanes 0–2 (lane 3 is 0).
    ///
    /// # Safety
    /// `p` is valid for reading three f64.
    #[inline(always)]
    pub unsafe fn load3(p: *const f64) -> F4 {
        let hi = _mm_load_sd(p.add(2));
        F([_mm256_insertf128_pd::<1>(
            _mm256_castpd128_pd256(_mm_loadu_pd(p)),
            hi,
        )])
    }
    /// Stores lanes 0–2 to `p[0..3]`.
    ///
    /// # Safety
    /// `p` is valid for writing three f64.
    #[inline(always)]
    pub unsafe fn store3(self, p: *mut f64) {
        _mm_storeu_pd(p, _mm256_castpd256_pd128(self.0[0]));
        _mm_store_sd(p.add(2), _mm256_extractf128_pd::<1>(self.0[0]));
    }
    /// Largest lane (lanes not NaN).
    #[inline(always)]
    pub fn max_lane(self) -> f64 {
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests): lane values exist nowhere else.
        unsafe {
            let m = _mm_max_pd(
                _mm256_castpd256_pd128(self.0[0]),
                _mm256_extractf128_pd::<1>(self.0[0]),
            );
            _mm_cvtsd_f64(_mm_max_sd(m, _mm_unpackhi_pd(m, m)))
        }
    }
    /// The lanes as an array.
    #[inline(always)]
    pub fn to_array(self) -> [f64; 4] {
        // SAFETY: `__m256d` and `[f64; 4]` have the same size, and any bits
        // are an f64.
        unsafe { std::mem::transmute(self.0[0]) }
    }
}

impl<const W: usize> M<W> {
    /// All lanes set where `b`, else none.
    #[inline(always)]
    pub fn splat(b: bool) -> Self {
        // A load: without AVX2 a broadcast of -(b as i64) takes eight
        // integer shuffles and shifts.
        static BOTH: [[u64; 4]; 2] = [[0; 4], [u64::MAX; 4]];
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests); the load reads a static table in
        // bounds.
        unsafe {
            M(each(|_| {
                _mm256_loadu_pd(BOTH[b as usize].as_ptr() as *const f64)
            }))
        }
    }
    /// Per lane: `a` where the mask is set, else `b`.
    #[inline(always)]
    pub fn select(self, a: F<W>, b: F<W>) -> F<W> {
        // (m ∧ a) ∨ (¬m ∧ b): masks are all ones or all zeros per lane.
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests): lane values exist nowhere else.
        unsafe {
            F(each(|g| {
                _mm256_or_pd(
                    _mm256_and_pd(self.0[g], a.0[g]),
                    _mm256_andnot_pd(self.0[g], b.0[g]),
                )
            }))
        }
    }
    /// Bit k set when lane k is set.
    #[inline(always)]
    pub fn bits(self) -> u32 {
        let mut b = 0;
        for g in 0..W {
            // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
            // AVX kernels and their tests): lane values exist nowhere else.
            b |= unsafe { (_mm256_movemask_pd(self.0[g]) as u32) << (4 * g) };
        }
        b
    }
    /// Per lane: vector `a` where the mask is set, else `b`.
    #[inline(always)]
    pub fn select_v(self, a: V<W>, b: V<W>) -> V<W> {
        V {
            x: self.select(a.x, b.x),
            y: self.select(a.y, b.y),
            z: self.select(a.z, b.z),
        }
    }
}

macro_rules! binop {
    ($tr:ident, $f:ident, $intr:ident) => {
        impl<const W: usize> $tr for F<W> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, b: Self) -> Self {
                // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
                // AVX kernels and their tests): lane values exist nowhere else.
                unsafe { F(each(|g| $intr(self.0[g], b.0[g]))) }
            }
        }
    };
}
binop!(Add, add, _mm256_add_pd);
binop!(Sub, sub, _mm256_sub_pd);
binop!(Mul, mul, _mm256_mul_pd);
binop!(Div, div, _mm256_div_pd);

/// The lane type as a [`Real`]: the same instructions as its inherent
/// methods, so a law written over [`Real`] compiles to the hand-written
/// lane code.
impl<const W: usize> Real for F<W> {
    type Mask = M<W>;
    type Vec = V<W>;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        F::splat(x)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        F::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        F::abs(self)
    }
    #[inline(always)]
    fn max_zero(self) -> Self {
        F::max_zero(self)
    }
    #[inline(always)]
    fn lt(self, b: Self) -> M<W> {
        F::lt(self, b)
    }
    #[inline(always)]
    fn le(self, b: Self) -> M<W> {
        F::le(self, b)
    }
    #[inline(always)]
    fn gt(self, b: Self) -> M<W> {
        F::gt(self, b)
    }
    #[inline(always)]
    fn eq(self, b: Self) -> M<W> {
        F::eq(self, b)
    }
}

/// Both branches are evaluated, then blended lane by lane.
impl<const W: usize> Select<M<W>> for F<W> {
    #[inline(always)]
    fn select(m: M<W>, a: impl FnOnce() -> Self, b: impl FnOnce() -> Self) -> Self {
        m.select(a(), b())
    }
}

/// Both branches are evaluated, then blended lane by lane.
impl<const W: usize> Select<M<W>> for V<W> {
    #[inline(always)]
    fn select(m: M<W>, a: impl FnOnce() -> Self, b: impl FnOnce() -> Self) -> Self {
        m.select_v(a(), b())
    }
}

impl<const W: usize> Vector<F<W>> for V<W> {
    #[inline(always)]
    fn zero() -> Self {
        V::zero()
    }
    #[inline(always)]
    fn dot(self, b: Self) -> F<W> {
        V::dot(self, b)
    }
    #[inline(always)]
    fn norm_squared(self) -> F<W> {
        V::norm_squared(self)
    }
    #[inline(always)]
    fn scale(self, s: F<W>) -> Self {
        V::scale(self, s)
    }
    #[inline(always)]
    fn div(self, s: F<W>) -> Self {
        V::div(self, s)
    }
}

impl<const W: usize> AddAssign for F<W> {
    #[inline(always)]
    fn add_assign(&mut self, b: Self) {
        *self = *self + b;
    }
}

impl<const W: usize> Neg for F<W> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests): lane values exist nowhere else.
        unsafe { F(each(|g| _mm256_xor_pd(_mm256_set1_pd(-0.0), self.0[g]))) }
    }
}

/// 4W 3-vectors, one per lane.
#[derive(Clone, Copy)]
pub struct V<const W: usize> {
    /// x components.
    pub x: F<W>,
    /// y components.
    pub y: F<W>,
    /// z components.
    pub z: F<W>,
}

impl<const W: usize> V<W> {
    /// (x, x, x) in every lane.
    #[inline(always)]
    pub fn splat(x: f64) -> Self {
        V {
            x: F::splat(x),
            y: F::splat(x),
            z: F::splat(x),
        }
    }
    /// The zero vector in every lane.
    #[inline(always)]
    pub fn zero() -> Self {
        V {
            x: F::zero(),
            y: F::zero(),
            z: F::zero(),
        }
    }
    /// The 3-vectors at `p[3 o[g][l]..3 o[g][l] + 3]` (an array of
    /// `[f64; 3]`).
    ///
    /// # Safety
    /// Those elements are valid for reading.
    #[inline(always)]
    pub unsafe fn gather(p: *const f64, o: Offsets<W>) -> Self {
        let mut x = [_mm256_setzero_pd(); W];
        let (mut y, mut z) = (x, x);
        for g in 0..W {
            let at = |l: usize| p.add(3 * o[g][l]);
            let xy = |a: usize, b: usize| {
                _mm256_insertf128_pd::<1>(
                    _mm256_castpd128_pd256(_mm_loadu_pd(at(a))),
                    _mm_loadu_pd(at(b)),
                )
            };
            // (x0 y0 x2 y2) and (x1 y1 x3 y3).
            let (a, b) = (xy(0, 2), xy(1, 3));
            x[g] = _mm256_unpacklo_pd(a, b);
            y[g] = _mm256_unpackhi_pd(a, b);
            z[g] = gather1(p.add(2), o[g].map(|k| 3 * k));
        }
        V {
            x: F(x),
            y: F(y),
            z: F(z),
        }
    }
    /// Stores lane 4g + l to `p[3 o[g][l]..3 o[g][l] + 3]`, lanes in order.
    ///
    /// # Safety
    /// Those elements are valid for writing.
    #[inline(always)]
    pub unsafe fn scatter(self, p: *mut f64, o: Offsets<W>) {
        for (g, o) in o.iter().enumerate() {
            for (v, &o) in self.part(g).lanes().iter().zip(o) {
                v.store3(p.add(3 * o));
            }
        }
    }
    /// Register g of each component as a four-lane vector.
    #[inline(always)]
    pub fn part(self, g: usize) -> V4 {
        V {
            x: self.x.part(g),
            y: self.y.part(g),
            z: self.z.part(g),
        }
    }
    /// self · b = (x·x + y·y) + z·z, as nalgebra sums it.
    #[inline(always)]
    pub fn dot(self, b: Self) -> F<W> {
        self.x * b.x + self.y * b.y + self.z * b.z
    }
    /// |self|².
    #[inline(always)]
    pub fn norm_squared(self) -> F<W> {
        self.dot(self)
    }
    /// self × b, as nalgebra forms it.
    #[inline(always)]
    pub fn cross(self, b: Self) -> Self {
        V {
            x: self.y * b.z - self.z * b.y,
            y: self.z * b.x - self.x * b.z,
            z: self.x * b.y - self.y * b.x,
        }
    }
    /// self · s per component.
    #[inline(always)]
    pub fn scale(self, s: F<W>) -> Self {
        V {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
    /// self / s per component.
    #[inline(always)]
    pub fn div(self, s: F<W>) -> Self {
        V {
            x: self.x / s,
            y: self.y / s,
            z: self.z / s,
        }
    }
}

impl V4 {
    /// Lane l as (x, y, z, 0), for l = 0..4.
    #[inline(always)]
    pub fn lanes(self) -> [F4; 4] {
        // SAFETY: AVX intrinsics, in code that holds an `Avx` token (the
        // AVX kernels and their tests): lane values exist nowhere else.
        unsafe {
            let (x, y, z, o) = (self.x.0[0], self.y.0[0], self.z.0[0], _mm256_setzero_pd());
            let (xy02, xy13) = (_mm256_unpacklo_pd(x, y), _mm256_unpackhi_pd(x, y));
            let (z02, z13) = (_mm256_unpacklo_pd(z, o), _mm256_unpackhi_pd(z, o));
            [
                F([_mm256_permute2f128_pd::<0x20>(xy02, z02)]),
                F([_mm256_permute2f128_pd::<0x20>(xy13, z13)]),
                F([_mm256_permute2f128_pd::<0x31>(xy02, z02)]),
                F([_mm256_permute2f128_pd::<0x31>(xy13, z13)]),
            ]
        }
    }
}

impl<const W: usize> Add for V<W> {
    type Output = Self;
    #[inline(always)]
    fn add(self, b: Self) -> Self {
        V {
            x: self.x + b.x,
            y: self.y + b.y,
            z: self.z + b.z,
        }
    }
}

impl<const W: usize> Sub for V<W> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, b: Self) -> Self {
        V {
            x: self.x - b.x,
            y: self.y - b.y,
            z: self.z - b.z,
        }
    }
}

impl<const W: usize> Neg for V<W> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        V {
            x: -self.x,
            y: -self.y,
            z: -self.z,
        }
    }
}
