//! Little-endian packing of what ranks exchange: a [`Writer`] appends
//! numbers to a byte buffer, a [`Reader`] takes them off in the same order.

use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// Appends numbers to a byte buffer.
#[derive(Clone, Default)]
pub struct Writer {
    /// The bytes so far.
    pub buf: Vec<u8>,
}

impl Writer {
    /// Appends a `u8`.
    pub fn u8(&mut self, x: u8) {
        self.buf.push(x);
    }
    /// Appends a `u32`.
    pub fn u32(&mut self, x: u32) {
        self.buf.extend_from_slice(&x.to_le_bytes());
    }
    /// Appends a `u64`.
    pub fn u64(&mut self, x: u64) {
        self.buf.extend_from_slice(&x.to_le_bytes());
    }
    /// Appends an `f64` (every bit, NaNs and signed zeros included).
    pub fn f64(&mut self, x: f64) {
        self.buf.extend_from_slice(&x.to_bits().to_le_bytes());
    }
    /// Appends a vector's three components.
    pub fn v3(&mut self, v: &V3) {
        for k in 0..3 {
            self.f64(v[k]);
        }
    }
}

/// Takes numbers off a byte buffer in the order a [`Writer`] put them.
pub struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `buf`.
    pub fn new(buf: &'a [u8]) -> Self {
        Reader { buf, at: 0 }
    }
    /// Whether every byte was read.
    pub fn is_done(&self) -> bool {
        self.at >= self.buf.len()
    }
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let b: [u8; N] = self.buf[self.at..self.at + N].try_into().expect("N bytes");
        self.at += N;
        b
    }
    /// Takes a `u8`.
    pub fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    /// Takes a `u32`.
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    /// Takes a `u64`.
    pub fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    /// Takes an `f64`.
    pub fn f64(&mut self) -> f64 {
        f64::from_bits(u64::from_le_bytes(self.take()))
    }
    /// Takes a vector.
    pub fn v3(&mut self) -> V3 {
        V3::new(self.f64(), self.f64(), self.f64())
    }
}

/// `v` as bytes.
pub fn u32s(v: &[u32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// The `u32`s of [`u32s`].
pub fn read_u32s(b: &[u8]) -> impl Iterator<Item = u32> + '_ {
    b.chunks_exact(4)
        .map(|c| u32::from_le_bytes(c.try_into().expect("4 bytes")))
}
