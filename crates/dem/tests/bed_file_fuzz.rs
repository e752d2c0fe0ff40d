//! A cached bed file damaged in any way (cut short, a count or length
//! field rewritten, random bytes written over it, bytes appended), with
//! its checksum left stale or forged to match, is refused with an error
//! that names the file: never a panic, never an allocation beyond what
//! the file's size can justify.
mod common;
#[path = "../../../tests/support/file_damage.rs"]
mod file_damage;
use common::*;
use cosim_dem::bed::{generate_or_load, Snapshot};
use file_damage::{damage, damaged, LARGEST};
use proptest::prelude::*;
use std::sync::atomic::Ordering;
use std::sync::OnceLock;

/// A sound bed file (40 settled spheres with their contact histories).
fn sound_file() -> &'static [u8] {
    static FILE: OnceLock<Vec<u8>> = OnceLock::new();
    FILE.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("cosim-bed-fuzz-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let bed = generate_or_load(&soil_bed(), &dir).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        bed.snapshot.file_bytes()
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn a_damaged_bed_file_is_refused_naming_it(d in damage(), reseal in any::<bool>()) {
        let good = sound_file();
        let bytes = damaged(good, &d, reseal);
        let path = std::env::temp_dir().join(format!("cosim-bed-fuzz-{}.bin", std::process::id()));
        std::fs::write(&path, &bytes).unwrap();
        LARGEST.store(0, Ordering::Relaxed);
        let read = Snapshot::read(&path);
        let largest = LARGEST.load(Ordering::Relaxed);
        let bound = 2 * bytes.len() + (1 << 20);
        prop_assert!(largest <= bound, "{d:?}: allocated {largest} bytes for a {}-byte file", bytes.len());
        match read {
            Ok(s) => prop_assert!(s.file_bytes() == bytes, "{d:?} accepted as another bed"),
            Err(e) => {
                let text = e.to_string();
                prop_assert!(text.contains(&path.display().to_string()), "{d:?}: {text}");
            }
        }
    }
}
