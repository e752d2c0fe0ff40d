//! The bed seeds of an ensemble: `--seeds 1..5` (a range, both ends
//! included), `--seeds 1,4,7` (a list) or both (`1..3,7`), or a scene's
//! `[ensemble] seeds`.

use std::path::Path;

use cosim_scene::MAX_BED_SEED;

/// The most runs one ensemble may ask for (a typo such as `1..10000000`
/// is refused, not started).
pub const MAX_SEEDS: u64 = 10_000;

/// Why a seed list was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SeedsError {
    #[error("--seeds: no seeds given (write a range such as 1..5 or a list such as 1,4,7)")]
    Empty,
    #[error("--seeds: {item:?} is not a bed seed (a whole number from 0 to {max}; a range is written 1..5)", max = MAX_BED_SEED)]
    NotASeed { item: String },
    #[error("--seeds: the range {item:?} runs backwards; write it low..high")]
    Backwards { item: String },
    #[error("--seeds: {count} seeds; at most {max} in one ensemble", max = MAX_SEEDS)]
    TooMany { count: u64 },
    #[error("--seeds: seed {seed} is listed twice; each seed is one bed realisation")]
    Repeated { seed: u64 },
    #[error("--set bed.seed={value}: an ensemble sets bed.seed for each of its runs; give the seeds with --seeds, or add --single for one run with this seed")]
    SeedOverridden { value: String },
}

/// Parses a `--seeds` list: comma-separated seeds and inclusive ranges
/// `a..b`, in the order given, each seed once.
pub fn parse_seeds(text: &str) -> Result<Vec<u64>, SeedsError> {
    let seed = |s: &str, item: &str| {
        s.trim()
            .parse::<u64>()
            .ok()
            .filter(|&v| v <= MAX_BED_SEED)
            .ok_or_else(|| SeedsError::NotASeed {
                item: item.to_string(),
            })
    };
    let mut seeds: Vec<u64> = Vec::new();
    for item in text.split(',').map(str::trim) {
        if item.is_empty() {
            continue;
        }
        match item.split_once("..") {
            Some((a, b)) => {
                let (first, last) = (seed(a, item)?, seed(b, item)?);
                if first > last {
                    return Err(SeedsError::Backwards {
                        item: item.to_string(),
                    });
                }
                let count = seeds.len() as u64 + (last - first).saturating_add(1);
                if count > MAX_SEEDS {
                    return Err(SeedsError::TooMany { count });
                }
                seeds.extend(first..=last);
            }
            None => seeds.push(seed(item, item)?),
        }
    }
    if seeds.is_empty() {
        return Err(SeedsError::Empty);
    }
    if seeds.len() as u64 > MAX_SEEDS {
        return Err(SeedsError::TooMany {
            count: seeds.len() as u64,
        });
    }
    match cosim_scene::repeated_seed(&seeds) {
        Some((_, j)) => Err(SeedsError::Repeated { seed: seeds[j] }),
        None => Ok(seeds),
    }
}

/// The seeds `cosim run` runs: none (one run) with `--single`; those of
/// `--seeds`; else the scene's `[ensemble] seeds`, if it has them. `set`
/// is the command's `--set` list, `overrides` all it applies (the preset's
/// too). A scene that does not load gives none here: the run refuses it
/// with its own message.
pub fn seeds_to_run(
    scene: &Path,
    seeds: Option<&str>,
    single: bool,
    set: &[(String, String)],
    overrides: &[(String, String)],
) -> Result<Option<Vec<u64>>, SeedsError> {
    if single {
        return Ok(None);
    }
    let seeds = match seeds {
        Some(text) => Some(parse_seeds(text)?),
        None => cosim_scene::load_with_overrides(scene, overrides)
            .ok()
            .and_then(|s| s.ensemble)
            .map(|e| e.seeds),
    };
    if seeds.is_some() {
        if let Some((_, value)) = set.iter().find(|(k, _)| k == "bed.seed") {
            return Err(SeedsError::SeedOverridden {
                value: value.clone(),
            });
        }
    }
    Ok(seeds)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_include_both_ends_and_lists_keep_their_order() {
        assert_eq!(parse_seeds("1..5"), Ok(vec![1, 2, 3, 4, 5]));
        assert_eq!(parse_seeds("1,4,7"), Ok(vec![1, 4, 7]));
        assert_eq!(parse_seeds(" 7, 1..3 "), Ok(vec![7, 1, 2, 3]));
        assert_eq!(parse_seeds("0"), Ok(vec![0]));
        assert_eq!(parse_seeds("3..3"), Ok(vec![3]));
        assert_eq!(parse_seeds("1,2,"), Ok(vec![1, 2]));
        assert_eq!(
            parse_seeds(&MAX_BED_SEED.to_string()),
            Ok(vec![MAX_BED_SEED])
        );
    }

    #[test]
    fn bad_seed_lists_are_refused_naming_the_problem() {
        let refused = |text: &str| parse_seeds(text).unwrap_err().to_string();
        assert_eq!(parse_seeds(""), Err(SeedsError::Empty));
        assert_eq!(parse_seeds(" , "), Err(SeedsError::Empty));
        for bad in ["-1", "1.5", "x", "1..", "..3", "1...3", "1..2..3", "1-3"] {
            let e = refused(bad);
            assert!(e.contains("is not a bed seed"), "{bad}: {e}");
            assert!(e.contains("--seeds"), "{bad}: {e}");
        }
        let too_big = (MAX_BED_SEED + 1).to_string();
        assert!(refused(&too_big).contains(&too_big));
        assert_eq!(
            parse_seeds("5..1"),
            Err(SeedsError::Backwards {
                item: "5..1".into()
            })
        );
        assert!(refused("5..1").contains("low..high"));
        assert_eq!(parse_seeds("1,4,1"), Err(SeedsError::Repeated { seed: 1 }));
        assert_eq!(parse_seeds("1..3,2"), Err(SeedsError::Repeated { seed: 2 }));
        assert_eq!(
            parse_seeds("0..99999999999"),
            Err(SeedsError::TooMany {
                count: 100_000_000_000
            })
        );
    }

    #[test]
    fn single_runs_once_and_an_explicit_seed_conflicts_with_an_ensemble() {
        let scene =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sphere_drop_small.toml");
        let set = vec![("bed.seed".to_string(), "4".to_string())];
        assert_eq!(
            seeds_to_run(&scene, Some("1..3"), true, &set, &set),
            Ok(None)
        );
        assert_eq!(seeds_to_run(&scene, None, false, &set, &set), Ok(None));
        assert_eq!(
            seeds_to_run(&scene, Some("1..2"), false, &[], &[]),
            Ok(Some(vec![1, 2]))
        );
        assert_eq!(
            seeds_to_run(&scene, Some("1..2"), false, &set, &set),
            Err(SeedsError::SeedOverridden { value: "4".into() })
        );
    }

    #[test]
    fn a_scene_ensemble_table_gives_the_seeds_unless_the_command_names_others() {
        let small =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sphere_drop_small.toml");
        let dir = std::env::temp_dir().join(format!("cosim-seeds-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let scene = dir.join("ensemble.toml");
        let text = std::fs::read_to_string(small).unwrap();
        std::fs::write(&scene, format!("{text}\n[ensemble]\nseeds = [2, 5]\n")).unwrap();
        assert_eq!(
            seeds_to_run(&scene, None, false, &[], &[]),
            Ok(Some(vec![2, 5]))
        );
        assert_eq!(
            seeds_to_run(&scene, Some("7"), false, &[], &[]),
            Ok(Some(vec![7]))
        );
        assert_eq!(seeds_to_run(&scene, None, true, &[], &[]), Ok(None));
        let set = vec![("bed.seed".to_string(), "3".to_string())];
        assert!(matches!(
            seeds_to_run(&scene, None, false, &set, &set),
            Err(SeedsError::SeedOverridden { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
