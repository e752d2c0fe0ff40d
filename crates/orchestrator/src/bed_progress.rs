//! Bed preparation on the console: which bed (calibration column or the
//! bed itself), its settling steps, the kinetic energy per particle against
//! the level that ends settling, and an estimate of the time left. On a
//! terminal it is one line redrawn; otherwise (a log) a line every
//! [`LOG_EVERY`].

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use cosim_dem::bed::{BedProgress, Preparing, Settling};

/// How often a line is written when stderr is not a terminal.
pub const LOG_EVERY: Duration = Duration::from_secs(15);

/// The console observer of bed preparation.
pub struct BedBar {
    bar: Option<indicatif::ProgressBar>,
    /// The bed being generated, as words.
    label: String,
    started: Instant,
    last_line: Option<Instant>,
    /// (seconds since `started`, ln of the kinetic energy per particle) of
    /// each peak of the energy since its highest (settling zeroes the
    /// velocities at each peak, so the peaks are the envelope that falls),
    /// for the estimate of the time left.
    peaks: Vec<(f64, f64)>,
    /// The last report, and whether the energy was rising into it.
    last: Option<(f64, f64, bool)>,
}

impl BedBar {
    pub fn new() -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::with_draw_target(
                None,
                indicatif::ProgressDrawTarget::stderr_with_hz(4),
            );
            if let Ok(style) = indicatif::ProgressStyle::with_template("{elapsed_precise} {msg}") {
                bar.set_style(style);
            }
            bar
        });
        Self {
            bar,
            label: String::new(),
            started: Instant::now(),
            last_line: None,
            peaks: Vec::new(),
            last: None,
        }
    }

    fn show(&mut self, text: String, force_line: bool) {
        match &self.bar {
            Some(bar) => bar.set_message(text),
            None => {
                let due = self.last_line.is_none_or(|t| t.elapsed() >= LOG_EVERY);
                if force_line || due {
                    eprintln!("{text}");
                    self.last_line = Some(Instant::now());
                }
            }
        }
    }

    /// Clears the line (the caller prints the bed's summary after).
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

impl Default for BedBar {
    fn default() -> Self {
        Self::new()
    }
}

/// Seconds left at time `now` until ln KE reaches ln `threshold`, by a
/// least-squares line through `decay` (seconds, ln KE); `None` while it
/// does not fall or with fewer than three points.
pub fn time_left(decay: &[(f64, f64)], threshold: f64, now: f64) -> Option<f64> {
    if decay.len() < 3 {
        return None;
    }
    let n = decay.len() as f64;
    let (st, sy) = decay
        .iter()
        .fold((0.0, 0.0), |(a, b), &(t, y)| (a + t, b + y));
    let (mt, my) = (st / n, sy / n);
    let (sxy, sxx) = decay.iter().fold((0.0, 0.0), |(a, b), &(t, y)| {
        (a + (t - mt) * (y - my), b + (t - mt) * (t - mt))
    });
    let slope = sxy / sxx;
    let crossing = mt + (threshold.ln() - my) / slope;
    (slope < 0.0).then(|| (crossing - now).max(0.0))
}

impl BedProgress for BedBar {
    fn begin(&mut self, what: Preparing, particles: usize, cached: bool) {
        if cached {
            return;
        }
        self.label = match what {
            Preparing::Column {
                index,
                settle_friction,
            } => format!(
                "bed: calibration column {index} ({particles} particles, settle friction {settle_friction:.4})"
            ),
            Preparing::CalibrationBed {
                seed,
                settle_friction,
            } => format!(
                "bed: calibration bed of seed {seed} ({particles} particles, settle friction {settle_friction:.4})"
            ),
            Preparing::Bed { settle_friction } => {
                format!("bed: settling the bed ({particles} particles, settle friction {settle_friction:.4})")
            }
        };
        self.started = Instant::now();
        self.peaks.clear();
        self.last = None;
        let text = format!("{}: inserting particles", self.label);
        self.show(text, true);
    }

    fn settling(&mut self, s: &Settling) {
        let t = self.started.elapsed().as_secs_f64();
        if s.ke_per_particle > 0.0 {
            let y = s.ke_per_particle.ln();
            if let Some((t0, y0, rising)) = self.last {
                if y < y0 && rising {
                    // Fit the fall of the peaks from the highest on (the
                    // particles first gain energy as they drop into place).
                    if self.peaks.iter().all(|&(_, p)| y0 >= p) {
                        self.peaks.clear();
                    }
                    self.peaks.push((t0, y0));
                }
            }
            let rising = self.last.is_none_or(|(_, y0, _)| y >= y0);
            self.last = Some((t, y, rising));
        }
        let left = match time_left(&self.peaks, s.threshold, t) {
            Some(left) => format!("about {left:.0} s left"),
            None => "time left not yet known".into(),
        };
        let text = format!(
            "{}: step {} (at most {}), kinetic energy {:.2e} J per particle, settled below {:.1e}; {left}",
            self.label, s.steps, s.max_steps, s.ke_per_particle, s.threshold
        );
        self.show(text, false);
    }
}

#[cfg(test)]
mod tests {
    use super::time_left;

    #[test]
    fn an_exponential_decay_gives_the_time_to_the_threshold() {
        // KE = 1e-3 · e^(−t/2 s): reaches 1e-7 at t = 2 ln(1e4) s.
        let decay: Vec<(f64, f64)> = (0..10)
            .map(|i| {
                let t = i as f64;
                (t, (1e-3f64).ln() - t / 2.0)
            })
            .collect();
        let left = time_left(&decay, 1e-7, 9.0).unwrap();
        let expected = 2.0 * 1e4f64.ln() - 9.0;
        assert!((left - expected).abs() < 1e-9, "{left} vs {expected}");
    }

    #[test]
    fn no_estimate_while_the_energy_does_not_fall() {
        let flat: Vec<(f64, f64)> = (0..10).map(|i| (i as f64, -5.0)).collect();
        assert_eq!(time_left(&flat, 1e-7, 9.0), None);
        assert_eq!(time_left(&flat[..2], 1e-7, 9.0), None);
    }
}
