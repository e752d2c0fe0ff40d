//! Golden results: the small scenes' outputs, hashed, against the hashes the
//! current numerics give. A change that moves any bit of a result (a kernel's
//! rounding, the bed generator, a scheme's ordering, a CSV format) fails here
//! until the hashes are updated in the same commit, with the reason in its
//! message and the docs' figures regenerated.
//!
//! Each scene runs with a fresh bed cache, so the bed is the one this code
//! makes (a bed cached by an older build cannot hide a change).

mod common;

use std::path::Path;

use common::{out_dir, run_ok};
use sha2::{Digest, Sha256};

/// SHA-256 of `bodies.csv` and of `summary.json` less its wall time and run id.
struct Golden {
    scene: &'static str,
    has_bed: bool,
    bodies_csv: &'static str,
    summary: &'static str,
}

const GOLDEN: [Golden; 3] = [
    Golden {
        scene: "sphere_drop_small",
        has_bed: true,
        bodies_csv: "fe42a3c5d54fca405aa741cde560feabd2ec976fee24ba2d7a0ca92bf53935dd",
        summary: "e37631d0455e18fe6d3b2f13d0896ee56f9599ede88517d435b73c80bacd5e29",
    },
    Golden {
        scene: "pendulum",
        has_bed: false,
        bodies_csv: "10c62a525a2c230aca3e21188412d0006e60b049287e4da0ec7d9a04555bc35d",
        summary: "daf0e96f23de21779e975c8744a4d115e2876262c30142ded746be380536c6c3",
    },
    Golden {
        scene: "lander_legs",
        has_bed: true,
        bodies_csv: "6c6706b1e37ceb2c011e880bb6d18b61099782f270f14c1142b6b49b48a93731",
        summary: "aea5fce47ca4ef0d005129008605fb833b10bdb45089e6c99c12b3dbe7a69603",
    },
];

fn hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The summary without the figures that differ between identical runs.
fn summary_hash(dir: &Path) -> String {
    let mut v = common::summary(dir);
    let map = v.as_object_mut().expect("summary.json is an object");
    map.remove("wall_time_s");
    map.remove("run_id");
    let sorted: std::collections::BTreeMap<_, _> = map.iter().collect();
    hex(serde_json::to_string(&sorted).unwrap().as_bytes())
}

#[test]
fn small_scenes_give_the_golden_results_from_a_fresh_bed() {
    let mut wrong = Vec::new();
    for g in &GOLDEN {
        let dir = out_dir(&format!("golden-{}", g.scene));
        let cache = dir.with_extension("beds");
        let _ = std::fs::remove_dir_all(&cache);
        let scene = format!("configs/{}.toml", g.scene);
        let cache_key = format!("bed.cache_dir=\"{}\"", cache.display());
        let mut args = vec!["run", &scene, "-o", dir.to_str().unwrap()];
        if g.has_bed {
            args.extend(["--set", &cache_key]);
        }
        run_ok(&args);
        let bodies = hex(&std::fs::read(dir.join("bodies.csv")).unwrap());
        let summary = summary_hash(&dir);
        if bodies != g.bodies_csv {
            wrong.push(format!(
                "{}: bodies.csv hashes to {bodies}, golden {}",
                g.scene, g.bodies_csv
            ));
        }
        if summary != g.summary {
            wrong.push(format!(
                "{}: summary.json hashes to {summary}, golden {}",
                g.scene, g.summary
            ));
        }
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_dir_all(&cache);
    }
    assert!(
        wrong.is_empty(),
        "results moved (update the hashes only with the reason in the commit, \
         and regenerate the docs' figures):\n{}",
        wrong.join("\n")
    );
}
