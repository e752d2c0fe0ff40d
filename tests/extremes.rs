//! Stability at the extremes: the small scene with one setting pushed to an
//! extreme either completes with finite output and no energy created at the
//! body or in the particles, or stops early with a message naming the cause (and, for a time
//! step past the limit, the step that would be stable). Never NaN output,
//! never a silent garbage result. The table it prints is the README's.

mod common;

use common::{cosim, csv_columns, describe, out_dir, summary};
use std::path::Path;

/// Every value in every time-history CSV of a run folder parses as a finite
/// number (`bed_stats.csv` holds a key and a flag, not a history).
fn csv_all_finite(dir: &Path) -> bool {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .filter(|p| !p.ends_with("bed_stats.csv"))
        .all(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            text.lines().skip(1).all(|l| {
                l.split(',')
                    .all(|x| x.parse::<f64>().is_ok_and(|v| v.is_finite()))
            })
        })
}

/// The largest share, over the run, of the energy the particles could have
/// been given that they hold: (K + U − U₀) / (W_bodies + m_bed g H_bed), with
/// K the particles' kinetic energy, U the elastic energy stored in contacts,
/// W_bodies the work the bodies did on the particles and m_bed g H_bed a bound
/// on what gravity can release in a bed of height H_bed. Dissipation only
/// lowers the left side, so a value above 1 means energy was created.
fn particle_energy_share(dir: &Path, particle_mass: f64) -> f64 {
    let d = csv_columns(&dir.join("diagnostics.csv"), &["dem_kinetic_energy"]);
    let v = csv_columns(
        &dir.join("dem_values.csv"),
        &["particles", "stored_elastic_energy", "work_bodies"],
    );
    let (n, u, w) = (&v[0], &v[1], &v[2]);
    assert_eq!(d[0].len(), u.len());
    // The bed's height, from the DEM server's bed report.
    let h = summary(dir)["bed_height"].as_f64().expect("bed_height");
    let gravity = n[0] * particle_mass * 9.81 * h;
    d[0].iter()
        .zip(u.iter().zip(w))
        .map(|(k, (u, w))| (k + u - v[1][0]) / (w.max(0.0) + gravity))
        .fold(0.0, f64::max)
}

enum Outcome {
    Completed,
    Stopped(&'static [&'static str]),
}

#[test]
fn extreme_settings_complete_sanely_or_stop_naming_the_cause() {
    use Outcome::*;
    let m_p = 2203.0 * 4.0 / 3.0 * std::f64::consts::PI * 0.005f64.powi(3);
    let ratio = |k: f64| {
        let m = k * m_p;
        let i = 0.4 * m * 0.025f64.powi(2);
        vec![
            format!("bodies[0].mass={m}"),
            format!("bodies[0].inertia=[{i},{i},{i}]"),
        ]
    };
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let cases: Vec<(&str, Vec<String>, Outcome)> = vec![
        (
            "coupling interval 1e-3 s",
            s(&["coupling.interval=1e-3"]),
            Completed,
        ),
        (
            "DEM step 5e-5 s (at the binding limit: 20 steps per contact)",
            s(&["dem.dt=5e-5"]),
            Completed,
        ),
        (
            "DEM step 1.25e-4 s (0.97 of the Rayleigh limit)",
            s(&["dem.dt=1.25e-4", "coupling.interval=1.25e-4"]),
            Stopped(&["too large", "steps per Hertz contact", "suggested dt"]),
        ),
        (
            "DEM step 1e-3 s (1.6 Rayleigh steps)",
            s(&["dem.dt=1e-3", "coupling.interval=1e-3"]),
            Stopped(&["too large", "suggested dt"]),
        ),
        ("restitution 0.05", s(&["restitution=0.05"]), Completed),
        ("restitution 0.99", s(&["restitution=0.99"]), Completed),
        ("friction 0", s(&["friction=0.0"]), Completed),
        ("friction 1.5", s(&["friction=1.5"]), Completed),
        (
            "impact speed 1 m/s",
            s(&["bodies[0].velocity[2]=-1.0"]),
            Completed,
        ),
        (
            "impact speed 100 m/s",
            s(&["bodies[0].velocity[2]=-100.0", "duration=0.02"]),
            Stopped(&["too large", "travel per step", "suggested dt"]),
        ),
        (
            "impact speed 100 m/s at DEM step 4e-6 s",
            s(&[
                "bodies[0].velocity[2]=-100.0",
                "duration=0.01",
                "dem.dt=4e-6",
            ]),
            Stopped(&["overlap", "exceeds", "step"]),
        ),
        ("body/particle mass ratio 1", ratio(1.0), Completed),
        (
            "body/particle mass ratio 1e6",
            ratio(1e6),
            Stopped(&["overlap", "exceeds"]),
        ),
        (
            "particle stiffness E = 70 GPa",
            s(&["materials[0].shear_modulus=2.69e10"]),
            Stopped(&["too large", "suggested dt"]),
        ),
    ];
    let mut table = String::from("| setting | outcome |\n|---|---|\n");
    for (name, sets, expected) in cases {
        let dir = out_dir("extreme");
        let mut args = vec![
            "run".to_string(),
            "configs/sphere_drop_small.toml".to_string(),
            "-o".to_string(),
            dir.to_str().unwrap().to_string(),
        ];
        for x in &sets {
            args.push("--set".into());
            args.push(x.clone());
        }
        let argv: Vec<&str> = args.iter().map(|x| x.as_str()).collect();
        let out = cosim(&argv).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        let row = match expected {
            Completed => {
                assert!(out.status.success(), "{name}: {}", describe("run", &out));
                assert!(csv_all_finite(&dir), "{name}: non-finite output");
                let sm = summary(&dir);
                let rebound = sm["rebound_velocity_m_s"].as_f64().unwrap_or(0.0);
                let v0 = sets
                    .iter()
                    .find_map(|x| x.strip_prefix("bodies[0].velocity[2]="))
                    .map(|v| v.parse::<f64>().unwrap().abs())
                    .unwrap_or(2.0);
                // Gravity adds at most √(v0² + 2 g h) over the 5.3 cm drop.
                let bound = (v0 * v0 + 2.0 * 9.81 * 0.053).sqrt();
                assert!(
                    rebound.abs() <= bound,
                    "{name}: rebound {rebound} m/s exceeds the impact speed {bound} m/s"
                );
                let share = particle_energy_share(&dir, m_p);
                assert!(
                    share <= 1.0,
                    "{name}: the particles hold {share} times the energy they could have been given"
                );
                let peak = sm["peak_deceleration_g"].as_f64().unwrap_or(0.0);
                format!(
                    "completed: peak {peak:.1} g, rebound {rebound:.3} m/s, particle energy ≤ {:.0} % of its bound",
                    (100.0 * share).ceil()
                )
            }
            Stopped(words) => {
                assert!(!out.status.success(), "{name}: completed, expected a stop");
                for w in words {
                    assert!(err.contains(w), "{name}: error does not say {w:?}: {err}");
                }
                if dir.exists() {
                    assert!(csv_all_finite(&dir), "{name}: non-finite output");
                }
                let line = err
                    .lines()
                    .find(|l| l.starts_with("error"))
                    .unwrap_or("")
                    .trim_start_matches("error: ");
                format!("stopped (exit {}): {line}", out.status.code().unwrap_or(-1))
            }
        };
        table.push_str(&format!("| {name} | {} |\n", row.replace('|', "/")));
        let _ = std::fs::remove_dir_all(&dir);
    }
    eprintln!("{table}");
}
