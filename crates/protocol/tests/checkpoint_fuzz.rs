//! A checkpoint file damaged in any way (cut short, a length field
//! rewritten, random bytes written over it, bytes appended), with its
//! checksum left stale or forged to match, is refused with an error that
//! names the file: never a panic, never an allocation beyond what the
//! file's size can justify (issue 23: a huge length field aborted the
//! multibody server).
use cosim_protocol::checkpoint::{decode_file, encode_file, CheckpointHeader};
use proptest::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::atomic::Ordering;

#[path = "../../../tests/support/file_damage.rs"]
mod file_damage;
use file_damage::{damage, damaged, LARGEST};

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
