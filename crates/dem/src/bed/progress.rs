//! What bed preparation reports while it runs. The caller passes the
//! observer in (a console bar, a log, or [`Silent`]); preparation calls it
//! between blocks of settling steps, never inside a step.

/// Which bed is being prepared.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Preparing {
    /// A calibration column (a narrow bed that finds the settle friction
    /// for a target packing), the `index`-th of this preparation (from 1),
    /// settled with friction `settle_friction`.
    Column { index: usize, settle_friction: f64 },
    /// The bed of seed `seed` that checks a calibration made for another
    /// seed's bed, settled with friction `settle_friction`.
    CalibrationBed { seed: u64, settle_friction: f64 },
    /// The bed itself, settled with friction `settle_friction`.
    Bed { settle_friction: f64 },
}

/// The state of one settling, after a block of steps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settling {
    /// Particles in the bed.
    pub particles: usize,
    /// Steps taken so far, and the most allowed.
    pub steps: usize,
    pub max_steps: usize,
    /// Kinetic energy per particle now \[J\] (it is set to zero at each
    /// kinetic-energy peak, so it falls in saw teeth).
    pub ke_per_particle: f64,
    /// The kinetic energy per particle below which settling ends \[J\].
    pub threshold: f64,
}

/// An observer of bed preparation.
pub trait BedProgress {
    /// Preparation of `what`, a bed of `particles`, begins; `cached` when it
    /// is read from the cache instead of generated.
    fn begin(&mut self, what: Preparing, particles: usize, cached: bool) {
        let _ = (what, particles, cached);
    }
    /// Insertion of the particles of the bed being generated is done.
    fn inserted(&mut self, particles: usize) {
        let _ = particles;
    }
    /// Settling has advanced (called every few hundred steps).
    fn settling(&mut self, state: &Settling) {
        let _ = state;
    }
}

/// Reports nothing.
pub struct Silent;

impl BedProgress for Silent {}
