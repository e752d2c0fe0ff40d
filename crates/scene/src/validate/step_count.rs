//! Lower bounds on the DEM time step: a step so small that the run needs
//! more steps than any machine can take (in all, or within one coupling
//! interval's deadline) is refused before anything starts. The upper bound,
//! the Rayleigh/Hertz stability limit, is checked by the DEM side's
//! time-step report (`cosim validate` prints it).

use super::Checker;
use crate::schema::{Dem, Scene};

/// Most DEM steps one run may take.
pub const MAX_DEM_STEPS_PER_RUN: f64 = 1e9;

/// Least wall time one particle-step takes on any machine \[s\]: the
/// stepping costs some 500–900 instructions per particle-step
/// (docs/perf-log.md), 1 ns is that work spread over 50 fast cores.
pub const MIN_SECONDS_PER_PARTICLE_STEP: f64 = 1e-9;

/// Share of the container's floor area the run keeps (1 without a footprint).
fn footprint_share(bed: &crate::schema::Bed) -> f64 {
    let area = |lo: [f64; 2], hi: [f64; 2]| (hi[0] - lo[0]) * (hi[1] - lo[1]);
    let container = area(
        [bed.container_min[0], bed.container_min[1]],
        [bed.container_max[0], bed.container_max[1]],
    );
    match bed.run_footprint {
        Some([lo, hi]) if container > 0.0 => (area(lo, hi) / container).clamp(0.0, 1.0),
        _ => 1.0,
    }
}

/// Refuses a `dem.dt` whose run needs more than [`MAX_DEM_STEPS_PER_RUN`]
/// steps, or whose steps in one coupling interval cannot finish within
/// `coupling.step_deadline_s` even at [`MIN_SECONDS_PER_PARTICLE_STEP`].
pub(super) fn check_step_count(c: &mut Checker, scene: &Scene, dem: &Dem) {
    let dt = dem.dt;
    if !(dt.is_finite() && dt > 0.0 && scene.duration.is_finite() && scene.duration > 0.0) {
        return;
    }
    let min_dt = scene.duration / MAX_DEM_STEPS_PER_RUN;
    if dt < min_dt {
        c.push(
            "dem.dt",
            format!(
                "must be at least duration / {MAX_DEM_STEPS_PER_RUN:e} = {min_dt:.3e} s \
                 (a run of at most {MAX_DEM_STEPS_PER_RUN:e} DEM steps), got {dt:e}"
            ),
        );
        return;
    }
    let (Some(bed), interval, deadline) = (
        &scene.bed,
        scene.coupling.interval,
        scene.coupling.step_deadline_s,
    ) else {
        return;
    };
    if !(interval.is_finite() && interval > 0.0 && deadline.is_finite() && deadline > 0.0) {
        return;
    }
    let particles = bed.count as f64 * footprint_share(bed);
    let least_wall = interval / dt * particles * MIN_SECONDS_PER_PARTICLE_STEP;
    if least_wall > deadline {
        let min_dt = interval * particles * MIN_SECONDS_PER_PARTICLE_STEP / deadline;
        c.push(
            "dem.dt",
            format!(
                "{:.3e} DEM steps per coupling interval of {particles} particles take at least \
                 {least_wall:.3e} s (at {MIN_SECONDS_PER_PARTICLE_STEP:e} s per particle-step), \
                 more than coupling.step_deadline_s = {deadline} s: must be at least {min_dt:.3e} s, \
                 got {dt:e}",
                interval / dt
            ),
        );
    }
}
