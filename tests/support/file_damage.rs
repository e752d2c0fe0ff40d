//! Shared by the file-reader fuzz suites (`crates/dem/tests/bed_file_fuzz.rs`,
//! `crates/protocol/tests/checkpoint_fuzz.rs`, which include it with
//! `#[path]`): an allocator that records the largest single request, and
//! the ways a sealed file (`cosim_framing::seal`) gets damaged.
use proptest::prelude::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The system allocator, recording the largest single request.
pub struct Largest;

pub static LARGEST: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is forwarded unchanged to the system allocator, which
// upholds GlobalAlloc's contract; the counter has no effect on it.
unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: the caller's layout is passed on as given.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: ptr was allocated by System.alloc with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        // SAFETY: ptr was allocated by System with this layout.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Largest = Largest;

/// One way a file gets damaged.
#[derive(Clone, Debug)]
pub enum Damage {
    /// Cut to this share of its length.
    Truncate(f64),
    /// A 64-bit field at this share of the length set to a value.
    Length(f64, u64),
    /// Random bytes written over it from this share of the length.
    Overwrite(f64, Vec<u8>),
    /// Random bytes appended.
    Append(Vec<u8>),
}

pub fn damage() -> impl Strategy<Value = Damage> {
    let length = prop_oneof![
        Just(u64::MAX),
        Just(1u64 << 62),
        Just(1u64 << 40),
        Just(1u64 << 20),
        Just(60u64 << 20),
        0u64..64,
        any::<u64>(),
    ];
    prop_oneof![
        (0.0..1.0f64).prop_map(Damage::Truncate),
        (0.0..1.0f64, length).prop_map(|(at, n)| Damage::Length(at, n)),
        (0.0..1.0f64, proptest::collection::vec(any::<u8>(), 1..64))
            .prop_map(|(at, b)| Damage::Overwrite(at, b)),
        proptest::collection::vec(any::<u8>(), 1..64).prop_map(Damage::Append),
    ]
}

/// `good` with `d` applied; with `reseal` its checksum is made to match.
pub fn damaged(good: &[u8], d: &Damage, reseal: bool) -> Vec<u8> {
    let mut b = good.to_vec();
    let at = |share: f64, len: usize| ((share * len as f64) as usize).min(len.saturating_sub(1));
    match d {
        Damage::Truncate(share) => b.truncate(at(*share, good.len())),
        Damage::Length(share, n) => {
            let i = at(*share, good.len().saturating_sub(8));
            b[i..i + 8].copy_from_slice(&n.to_le_bytes());
        }
        Damage::Overwrite(share, bytes) => {
            let i = at(*share, good.len());
            for (k, x) in bytes.iter().enumerate() {
                if let Some(slot) = b.get_mut(i + k) {
                    *slot = *x;
                }
            }
        }
        Damage::Append(bytes) => b.extend_from_slice(bytes),
    }
    if reseal && b.len() >= 4 {
        b.truncate(b.len() - 4);
        cosim_framing::seal(&mut b);
    }
    b
}
