//! Impact metrics of one body, from its recorded time history: the paper's
//! four response metrics and the kinematic consistency of the pulse.

use serde::Serialize;

/// Standard gravity g₀ [m/s²], the unit of decelerations in g.
pub const G0: f64 = 9.80665;

/// One recorded sample of the impacting body, components along the "up" axis
/// (opposite to gravity).
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    /// End of the coupling interval \[s\].
    pub t: f64,
    /// Height of the reference point \[m\].
    pub height: f64,
    /// Upward velocity [m/s].
    pub velocity: f64,
    /// Upward contact force, mean over the interval \[N\].
    pub force: f64,
    /// Contact torque about the reference point, mean over the interval,
    /// world frame [N·m].
    pub torque: [f64; 3],
}

/// Fraction of the peak force that marks the start and end of the pulse, as
/// shock-pulse durations are read at 10 % of peak: in soft soil a body that
/// embeds keeps a long low tail of force (a few g while it creeps deeper),
/// which a lower threshold would count as impact.
pub const PULSE_THRESHOLD: f64 = 0.1;

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ImpactMetrics {
    pub body: String,
    /// Peak contact deceleration F/(m g₀) \[g\].
    pub peak_deceleration_g: f64,
    pub time_of_peak_s: f64,
    /// Upward velocity when the pulse ends [m/s].
    pub rebound_velocity_m_s: f64,
    /// Time between the force first exceeding and then falling below
    /// [`PULSE_THRESHOLD`] of its peak \[s\].
    pub impact_duration_s: f64,
    /// Whether the force fell below the threshold before the run ended;
    /// when false, the duration and the rebound velocity are those at the
    /// end of the run (lower bounds): run longer.
    pub pulse_complete: bool,
    /// Depth of the reference point below its height at first contact \[m\].
    pub max_penetration_m: f64,
    /// ∫F dt over the run [N·s].
    pub impulse_n_s: f64,
    /// v_end − v_start of the pulse from the recorded velocities [m/s].
    pub velocity_change_m_s: f64,
    /// ∫(F/m − g) dt over the pulse [m/s]; equals `velocity_change_m_s` for a
    /// consistent pulse.
    pub velocity_change_from_force_m_s: f64,
}

/// The numbers of [`ImpactMetrics`] as `summary.json` names them, with their
/// descriptions and units (every field but `body` and `pulse_complete`).
pub const IMPACT_METRICS: [(&str, &str); 8] = [
    ("peak_deceleration_g", "peak deceleration [g]"),
    ("time_of_peak_s", "time of peak [s]"),
    ("rebound_velocity_m_s", "rebound velocity [m/s]"),
    ("impact_duration_s", "impact duration [s]"),
    ("max_penetration_m", "max penetration [m]"),
    ("impulse_n_s", "impulse [N s]"),
    ("velocity_change_m_s", "velocity change [m/s]"),
    (
        "velocity_change_from_force_m_s",
        "velocity change from the force [m/s]",
    ),
];

/// Metrics of a body of mass `mass` \[kg\] under gravity `g` [m/s²] (magnitude),
/// `None` when it never touched anything.
pub fn impact(
    body: &str,
    mass: f64,
    g: f64,
    initial_velocity: f64,
    samples: &[Sample],
) -> Option<ImpactMetrics> {
    let (i_peak, peak) = samples
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.force.total_cmp(&b.1.force))
        .map(|(i, s)| (i, s.force))?;
    if peak <= 0.0 {
        return None;
    }
    let threshold = PULSE_THRESHOLD * peak;
    let start = samples[..=i_peak]
        .iter()
        .position(|s| s.force > threshold)?;
    let end_found = samples[i_peak..]
        .iter()
        .position(|s| s.force < threshold)
        .map(|j| i_peak + j);
    let end = end_found.unwrap_or(samples.len() - 1);
    let dt_of = |i: usize| {
        if i == 0 {
            samples[0].t
        } else {
            samples[i].t - samples[i - 1].t
        }
    };
    let impulse: f64 = samples
        .iter()
        .enumerate()
        .map(|(i, s)| s.force * dt_of(i))
        .sum();
    let pulse_force: f64 = (start..=end)
        .map(|i| (samples[i].force / mass - g) * dt_of(i))
        .sum();
    let v_before = if start == 0 {
        initial_velocity
    } else {
        samples[start - 1].velocity
    };
    let contact_height = contact_height(samples, start);
    let lowest = samples
        .iter()
        .map(|s| s.height)
        .fold(f64::INFINITY, f64::min);
    let t_start = if start == 0 {
        0.0
    } else {
        samples[start - 1].t
    };
    Some(ImpactMetrics {
        body: body.to_string(),
        peak_deceleration_g: peak / (mass * G0),
        time_of_peak_s: samples[i_peak].t,
        rebound_velocity_m_s: samples[end].velocity,
        impact_duration_s: samples[end].t - t_start,
        pulse_complete: end_found.is_some(),
        max_penetration_m: contact_height - lowest,
        impulse_n_s: impulse,
        velocity_change_m_s: samples[end].velocity - v_before,
        velocity_change_from_force_m_s: pulse_force,
    })
}

/// Height of the reference point when the pulse began (at sample `start`).
fn contact_height(samples: &[Sample], start: usize) -> f64 {
    if start == 0 {
        samples[0].height
    } else {
        samples[start - 1].height
    }
}

/// Writes the impacting body's time history as CSV: time \[s\], penetration
/// (depth of the reference point below its height when the pulse began,
/// negative before) \[m\], upward velocity [m/s], deceleration (upward
/// contact force / (m g₀)) \[g\], upward contact force \[N\] and contact torque
/// [N·m], the interval means of each coupling step. The file is replaced whole ([`crate::atomic_file`]).
pub fn write_history(
    path: &std::path::Path,
    mass: f64,
    samples: &[Sample],
) -> Result<(), crate::output::WriteError> {
    use std::io::Write;
    let peak = samples.iter().map(|s| s.force).fold(0.0, f64::max);
    let start = samples
        .iter()
        .position(|s| s.force > PULSE_THRESHOLD * peak)
        .unwrap_or(0);
    let h0 = if samples.is_empty() {
        0.0
    } else {
        contact_height(samples, start)
    };
    crate::atomic_file::write_with(path, |tmp| {
        let mut out = std::io::BufWriter::new(std::fs::File::create(tmp)?);
        writeln!(
            out,
            "t_s,penetration_m,velocity_m_s,deceleration_g,contact_force_n,torque_x_n_m,torque_y_n_m,torque_z_n_m"
        )?;
        for s in samples {
            writeln!(
                out,
                "{},{},{},{},{},{},{},{}",
                s.t,
                h0 - s.height,
                s.velocity,
                s.force / (mass * G0),
                s.force,
                s.torque[0],
                s.torque[1],
                s.torque[2]
            )?;
        }
        out.into_inner().map_err(|e| e.into_error()).map(drop)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A half-sine pulse F = F0 sin(πt/T) stopping a body from v0 (no gravity):
    /// peak F0/(m g₀), impulse 2F0T/π, duration T.
    #[test]
    fn half_sine_pulse_gives_its_analytic_metrics() {
        let (m, v0, big_t) = (12.05, -34.97, 4e-3);
        let f0 = -v0 * m * std::f64::consts::PI / (2.0 * big_t);
        let dt = 1e-6;
        let mut v = v0;
        let mut z = 0.0;
        let mut samples = Vec::new();
        let t0 = 1e-3;
        for k in 1..=8000 {
            let t = k as f64 * dt;
            let tm = t - 0.5 * dt - t0;
            let f = if (0.0..big_t).contains(&tm) {
                f0 * (std::f64::consts::PI * tm / big_t).sin()
            } else {
                0.0
            };
            v += f / m * dt;
            z += v * dt;
            samples.push(Sample {
                t,
                height: z,
                velocity: v,
                force: f,
                torque: [0.0; 3],
            });
        }
        let r = impact("shell", m, 0.0, v0, &samples).unwrap();
        assert!((r.peak_deceleration_g - f0 / (m * G0)).abs() / (f0 / (m * G0)) < 1e-6);
        assert!((r.time_of_peak_s - (t0 + big_t / 2.0)).abs() < 2e-6);
        assert!(
            (r.impulse_n_s - 2.0 * f0 * big_t / std::f64::consts::PI).abs() / r.impulse_n_s < 1e-5
        );
        // The pulse ends at 10 % of peak on its falling side, before the
        // force has taken the last (1 − cos(asin 0.1))/2 of the momentum.
        let left = v0 * (1.0 - 0.1f64.asin().cos()) / 2.0;
        assert!(
            (r.rebound_velocity_m_s - left).abs() < 1e-3,
            "{} vs {left}",
            r.rebound_velocity_m_s
        );
        // The 10 % threshold trims 2·asin(0.1)/π of the pulse.
        let trimmed = big_t * (1.0 - 2.0 * 0.1f64.asin() / std::f64::consts::PI);
        assert!(r.pulse_complete);
        assert!(
            (r.impact_duration_s - trimmed).abs() < 3e-6,
            "{} vs {trimmed}",
            r.impact_duration_s
        );
        assert!((r.velocity_change_m_s - r.velocity_change_from_force_m_s).abs() < 1e-3 * v0.abs());
        // Depth: ∫v dt over the pulse = v0 T (1/2 + 1/π²·...) computed numerically here.
        assert!(r.max_penetration_m > 0.0 && r.max_penetration_m < v0.abs() * big_t);
    }

    #[test]
    fn impact_metrics_lists_every_number_of_the_summary() {
        let m = ImpactMetrics {
            body: "b".into(),
            peak_deceleration_g: 1.0,
            time_of_peak_s: 1.0,
            rebound_velocity_m_s: 1.0,
            impact_duration_s: 1.0,
            pulse_complete: true,
            max_penetration_m: 1.0,
            impulse_n_s: 1.0,
            velocity_change_m_s: 1.0,
            velocity_change_from_force_m_s: 1.0,
        };
        let json = serde_json::to_value(&m).unwrap();
        let mut numbers: Vec<&str> = json
            .as_object()
            .unwrap()
            .iter()
            .filter(|(_, v)| v.is_number())
            .map(|(k, _)| k.as_str())
            .collect();
        let mut listed: Vec<&str> = IMPACT_METRICS.iter().map(|m| m.0).collect();
        numbers.sort_unstable();
        listed.sort_unstable();
        assert_eq!(numbers, listed);
    }

    #[test]
    fn a_body_that_never_touches_has_no_metrics() {
        let s = [Sample {
            t: 0.1,
            height: 1.0,
            velocity: -1.0,
            force: 0.0,
            torque: [0.0; 3],
        }];
        assert_eq!(impact("b", 1.0, 9.81, -1.0, &s), None);
    }
}
