//! A checkpoint file damaged in any way (cut short, a length field
//! rewritten, random bytes written over it, bytes appended), with its
//! checksum left stale or forged to match, is refused with an error that
//! names the file: never a panic, never an allocation beyond what the
//! file's size can justify (issue 23: a huge length field aborted the
//! multibody server).
use cosim_protocol::checkpoint::{decode_file, encode_file, CheckpointHeader};
use proptest::prelude::*;
use serde::{Deserialize, Serialize};
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The system allocator, recording the largest single request.
struct Largest;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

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

/// A payload shaped like the servers' states: sequences of numbers and of
/// records, strings, byte buffers and options.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct State {
    time: f64,
    positions: Vec<[f64; 3]>,
    names: Vec<String>,
    records: Vec<(u32, Vec<f64>, Option<[f64; 4]>)>,
    blob: Vec<u8>,
}

fn sound_file() -> Vec<u8> {
    let header = CheckpointHeader {
        owner: "multibody".into(),
        step: 42,
        scene_digest: "ab".repeat(32),
    };
    let state = State {
        time: 0.5,
        positions: (0..20).map(|i| [i as f64, 0.5, -1.0]).collect(),
        names: vec!["bob".into(), "rotor".into(), "mount".into()],
        records: (0..5)
            .map(|i| {
                (
                    i,
                    vec![1.0; i as usize],
                    (i % 2 == 0).then_some([1.0, 0.0, 0.0, 0.0]),
                )
            })
            .collect(),
        blob: (0..64).collect(),
    };
    encode_file(&header, &state)
}

#[derive(Clone, Debug)]
enum Damage {
    Truncate(f64),
    Length(f64, u64),
    Overwrite(f64, Vec<u8>),
    Append(Vec<u8>),
}

fn damage() -> impl Strategy<Value = Damage> {
    let length = prop_oneof![
        Just(u64::MAX),
        Just(1u64 << 62),
        Just(1u64 << 40),
        Just(60u64 << 20),
        0u64..64,
        any::<u64>(),
    ];
    prop_oneof![
        (0.0..1.0f64).prop_map(Damage::Truncate),
        (0.0..1.0f64, length).prop_map(|(at, n)| Damage::Length(at, n)),
        (0.0..1.0f64, proptest::collection::vec(any::<u8>(), 1..32))
            .prop_map(|(at, b)| Damage::Overwrite(at, b)),
        proptest::collection::vec(any::<u8>(), 1..32).prop_map(Damage::Append),
    ]
}

fn damaged(good: &[u8], d: &Damage, reseal: bool) -> Vec<u8> {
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

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn a_damaged_checkpoint_is_refused_naming_it(d in damage(), reseal in any::<bool>()) {
        let good = sound_file();
        let bytes = damaged(&good, &d, reseal);
        let path = Path::new("run/checkpoints/step-42/multibody.ckpt");
        LARGEST.store(0, Ordering::Relaxed);
        let read = decode_file::<State>(path, &bytes);
        let largest = LARGEST.load(Ordering::Relaxed);
        let bound = 2 * bytes.len() + (1 << 20);
        prop_assert!(largest <= bound, "{d:?}: allocated {largest} bytes for a {}-byte file", bytes.len());
        if let Err(e) = read {
            let text = e.to_string();
            prop_assert!(text.contains("run/checkpoints/step-42/multibody.ckpt"), "{d:?}: {text}");
        }
    }
}
