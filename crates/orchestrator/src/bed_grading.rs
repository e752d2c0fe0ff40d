//! The grading of a sieve-curve bed in `summary.json`. The DEM server
//! writes `bed_grading.csv` into the run folder (per sieve: the target, the
//! modelled target and the realised mass percent passing) before it answers
//! `Ready`; the summary quotes the largest deviation read from it and the
//! mass percent of the curve left out below the cutoff. A bed of another
//! size kind gets neither key, so its summary is as before.

use std::path::{Path, PathBuf};

use cosim_dem::bed::SieveCurve;
use cosim_scene::{Scene, SizeDistribution};

/// The grading file the DEM server writes into the run folder.
pub const FILE: &str = "bed_grading.csv";

/// Key of the largest |realised − modelled target| over the sieves
/// \[percentage points of mass passing\].
pub const MAX_DEVIATION_KEY: &str = "bed_grading_max_deviation_percent";

/// Key of the mass percent of the curve finer than its cutoff (not
/// modelled) \[%\].
pub const UNMODELLED_KEY: &str = "bed_unmodelled_mass_percent";

/// Why the grading figures could not be read from the run folder.
#[derive(Debug, thiserror::Error)]
pub enum GradingError {
    #[error("{}: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: the header has no column {column:?}", path.display())]
    MissingColumn { path: PathBuf, column: &'static str },
    #[error("{}: line {line}: column {column:?} holds {text:?}, not a number", path.display())]
    NotANumber {
        path: PathBuf,
        line: usize,
        column: &'static str,
        text: String,
    },
}

/// The `summary.json` figures of a sieve-curve bed, by key: the largest
/// deviation of `dir/bed_grading.csv` and the unmodelled mass percent of
/// the scene's curve. None when the bed is not from a sieve curve.
pub fn summary_figures(
    scene: &Scene,
    dir: &Path,
) -> Option<Result<[(&'static str, f64); 2], GradingError>> {
    let Some(SizeDistribution::Sieve {
        sizes,
        passing,
        cutoff,
        scale_fines,
    }) = scene.particles.as_ref().map(|p| &p.size)
    else {
        return None;
    };
    let curve = SieveCurve {
        sizes: sizes.clone(),
        passing: passing.clone(),
        cutoff: *cutoff,
        scale_fines: *scale_fines,
    };
    Some(max_deviation(&dir.join(FILE)).map(|deviation| {
        [
            (MAX_DEVIATION_KEY, deviation),
            (UNMODELLED_KEY, curve.unmodelled_percent()),
        ]
    }))
}

/// Largest |realised − modelled target| over the rows of a grading CSV, as
/// `SieveCurve::max_deviation` gives it on the bed's spheres.
fn max_deviation(path: &Path) -> Result<f64, GradingError> {
    const MODELLED: &str = "modelled_target_percent";
    const REALISED: &str = "realised_passing_percent";
    let text = std::fs::read_to_string(path).map_err(|source| GradingError::Read {
        path: path.to_owned(),
        source,
    })?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let index = |column: &'static str| {
        header
            .iter()
            .position(|h| *h == column)
            .ok_or_else(|| GradingError::MissingColumn {
                path: path.to_owned(),
                column,
            })
    };
    let (modelled, realised) = (index(MODELLED)?, index(REALISED)?);
    let mut deviation = 0.0f64;
    for (k, line) in lines.enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        let number = |i: usize, column: &'static str| {
            let text = fields.get(i).copied().unwrap_or_default();
            text.parse::<f64>().map_err(|_| GradingError::NotANumber {
                path: path.to_owned(),
                line: k + 2,
                column,
                text: text.to_owned(),
            })
        };
        let (t, r) = (number(modelled, MODELLED)?, number(realised, REALISED)?);
        deviation = deviation.max((t - r).abs());
    }
    Ok(deviation)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_largest_deviation_is_read_by_column_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE);
        std::fs::write(
            &path,
            "sieve_m,target_passing_percent,modelled_target_percent,realised_passing_percent\n\
             0.008,10,0,0\n0.01,40,33.3,36.5\n0.014,100,100,100\n",
        )
        .unwrap();
        assert!((max_deviation(&path).unwrap() - 3.2).abs() < 1e-12);
        std::fs::write(&path, "sieve_m,realised_passing_percent\n0.01,3\n").unwrap();
        let err = max_deviation(&path).unwrap_err().to_string();
        assert!(err.contains("modelled_target_percent"), "{err}");
    }
}
