//! `dem.ranks` and `dem.launcher`: how many MPI ranks step the DEM side and
//! what starts them, and the features that do not run on several ranks yet
//! (refused here rather than failing in the run).

use super::Checker;
use crate::schema::{Dem, Scene};

/// Most DEM ranks a run may start.
pub const MAX_DEM_RANKS: usize = 4096;

pub(super) fn check_dem_ranks(c: &mut Checker, scene: &Scene, dem: &Dem) {
    if dem.ranks == 0 || dem.ranks > MAX_DEM_RANKS {
        c.push(
            "dem.ranks",
            format!("must be in 1..={MAX_DEM_RANKS}, got {}", dem.ranks),
        );
    }
    if dem.ranks <= 1 {
        return;
    }
    if dem.launcher.first().is_none_or(|p| p.trim().is_empty()) {
        c.push(
            "dem.launcher",
            "must name the program that starts the ranks (e.g. [\"mpirun\", \"-np\", \"{ranks}\"])",
        );
    }
    let single = |what: &str| {
        format!(
            "{what} does not run with dem.ranks = {} yet: remove it or set dem.ranks = 1",
            dem.ranks
        )
    };
    if scene.checkpoint.is_some() {
        c.push("checkpoint", single("checkpointing"));
    }
    if scene.coupling.interface_jacobian {
        c.push(
            "coupling.interface_jacobian",
            single("the interface Jacobian"),
        );
    }
    if scene
        .particles
        .as_ref()
        .is_some_and(|p| !p.templates.is_empty())
    {
        c.push("particles.templates", single("a bed of clumps"));
    }
}

#[cfg(test)]
mod tests {
    use crate::load::LoadError;
    use crate::overrides::load_with_overrides;
    use std::path::Path;

    /// The key of each refusal of the small scene with `overrides`.
    fn refused(overrides: &[(&str, &str)]) -> Vec<String> {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sphere_drop_small.toml");
        match load_with_overrides(&path, overrides) {
            Ok(_) => Vec::new(),
            Err(LoadError::Invalid { issues, .. }) => issues.into_iter().map(|i| i.key).collect(),
            Err(e) => panic!("{e}"),
        }
    }

    #[test]
    fn ranks_are_refused_with_what_does_not_run_on_ranks_yet() {
        assert!(refused(&[("dem.ranks", "4")]).is_empty());
        assert_eq!(refused(&[("dem.ranks", "0")]), ["dem.ranks"]);
        assert_eq!(
            refused(&[("dem.ranks", "2"), ("dem.launcher", "[]")]),
            ["dem.launcher"]
        );
        assert!(refused(&[("dem.ranks", "2"), ("dem.snapshot_interval", "0.01")]).is_empty());
        assert_eq!(
            refused(&[("dem.ranks", "2"), ("checkpoint", "{ every_steps = 10 }")]),
            ["checkpoint"]
        );
        assert!(refused(&[("dem.ranks", "1"), ("checkpoint", "{ every_steps = 10 }")]).is_empty());
    }
}
