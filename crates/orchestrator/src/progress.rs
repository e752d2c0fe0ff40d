//! The run's progress bar on the console: steps, simulated time, steps/s
//! and ETA, redrawn at most four times a second.

use std::time::Instant;

/// Progress of the coupling steps `first..steps`.
pub struct Progress {
    bar: indicatif::ProgressBar,
    first: u64,
    clock: Instant,
}

impl Progress {
    pub fn new(steps: u64, first: u64) -> Self {
        let bar = indicatif::ProgressBar::with_draw_target(
            Some(steps),
            indicatif::ProgressDrawTarget::stderr_with_hz(4),
        );
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} steps  {msg}  ETA {eta}",
        ) {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_position(first);
        Self {
            bar,
            first,
            clock: Instant::now(),
        }
    }

    /// Step `k`, which ended at `t_end` \[s\], is done (the bar moves every
    /// 16 steps).
    pub fn step_done(&self, k: u64, t_end: f64) {
        if k.is_multiple_of(16) {
            let rate = (k + 1 - self.first) as f64 / self.clock.elapsed().as_secs_f64().max(1e-9);
            self.bar.set_position(k + 1);
            self.bar
                .set_message(format!("t = {t_end:.5} s, {rate:.0} steps/s"));
        }
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
