//! Bed preparation reports to the observer its caller passes: which bed,
//! whether it came from the cache, and the settling as it goes; the bed it
//! makes is the one an unobserved preparation makes.
mod common;
use common::*;
use cosim_dem::bed::{
    generate_or_load, generate_or_load_with, BedProgress, BedSpec, Preparing, Settling,
};

#[derive(Default)]
struct Recorded {
    begun: Vec<(Preparing, usize, bool)>,
    inserted: Vec<usize>,
    settling: Vec<Settling>,
}

impl BedProgress for Recorded {
    fn begin(&mut self, what: Preparing, particles: usize, cached: bool) {
        self.begun.push((what, particles, cached));
    }
    fn inserted(&mut self, particles: usize) {
        self.inserted.push(particles);
    }
    fn settling(&mut self, state: &Settling) {
        self.settling.push(*state);
    }
}

#[test]
fn preparation_reports_the_bed_its_settling_and_the_cache() {
    let dir = std::env::temp_dir().join(format!("cosim-bed-progress-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let spec: BedSpec = soil_bed();
    let mut seen = Recorded::default();
    let bed = generate_or_load_with(&spec, &dir, &mut seen).unwrap();
    let friction = spec.settling_particle_friction();
    assert_eq!(
        seen.begun,
        vec![(
            Preparing::Bed {
                settle_friction: friction
            },
            spec.count,
            false
        )]
    );
    assert_eq!(seen.inserted, vec![spec.count]);
    assert!(!seen.settling.is_empty());
    let last = seen.settling.last().unwrap();
    assert_eq!(last.steps, bed.stats.settle_steps);
    assert!(last.ke_per_particle < last.threshold, "{last:?}");
    assert!(seen.settling.windows(2).all(|w| w[0].steps < w[1].steps));

    let mut again = Recorded::default();
    let cached = generate_or_load_with(&spec, &dir, &mut again).unwrap();
    assert!(cached.stats.from_cache);
    assert!(again.begun[0].2);
    assert!(again.inserted.is_empty() && again.settling.is_empty());

    let _ = std::fs::remove_dir_all(&dir);
    let unobserved = generate_or_load(&spec, &dir).unwrap();
    assert_eq!(unobserved.snapshot, bed.snapshot);
    let _ = std::fs::remove_dir_all(&dir);
}
