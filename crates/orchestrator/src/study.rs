//! `cosim study`: the speed–accuracy map as one command. From one scene it
//! builds a variant per setting of the knobs users trade, runs the finest
//! reference first and then each variant (child `cosim run --set ...`
//! processes), and reports each variant's wall time and the relative error of
//! the paper's four response metrics against the reference.
//!
//! Knobs (each varied alone from the scene; the scene itself is the
//! `baseline` row):
//! * DEM step: `dem.dt` = interval / n (the interval is kept, so it stays a
//!   whole number of DEM steps), labelled by its fraction of the Rayleigh
//!   step T_R;
//! * coupling interval: m DEM steps, from one step up to the paper's 1e-3 s;
//! * particle radius: coarser beds, r × 1.25 and × 1.5, through the
//!   `particles.radius` alias (the particle count scales by (r_old/r_new)³ so
//!   the bed keeps its volume);
//! * contact model: linear spring–dashpot instead of Hertz–Mindlin (see
//!   [`linear_stiffness`]);
//! * domain: the run keeps a footprint of 1/2 and 2/3 of the container's
//!   sides, centred on the first body's axis (`bed.run_footprint`; the bed
//!   itself is the scene's), unless the scene sets a footprint itself;
//! * bed packing: the scene's target packing fraction ± [`PACKING_STEP`]
//!   (targets [`UNSET_PACKING_TARGETS`] when it sets none; no rows when it
//!   fixes `bed.settle_friction` instead) — not a
//!   discretisation knob: its row shows what an uncertain packing costs;
//! * rolling resistance on/off, JKR cohesion on/off (on uses the scene's
//!   particle–particle surface energy, or the paper's 0.8 J/m² when the scene
//!   sets none);
//! * coupling scheme serial/parallel;
//! * interface Jacobian: serial at the intervals [`JACOBIAN_INTERVALS`] with
//!   `coupling.interface_jacobian` on (the plain serial rows at the same
//!   intervals are among the coupling-interval rows);
//! * implicit coupling: scheme `implicit` at the same intervals with each
//!   acceleration ([`IMPLICIT_ACCELERATIONS`]; `--quick`: IQN-ILS at the
//!   paper's 1e-3 s only), its runs per interval in the table;
//! * particle shape (not with `--quick`): spheres against clumps of 2, 4 and
//!   8 spheres without rolling resistance (see [`crate::study_shapes`]);
//! * each preset of the scene file (`[presets.NAME]`), all its keys at once.
//!
//! A setting whose folder already holds a completed run of the same resolved
//! scene is not run again, so a study repeated into the same folder (after a
//! stop, or with presets added to the scene) only runs what is new;
//! `--presets-only` keeps just the reference and the presets,
//! `--coupling-only` the reference, the baseline and the coupling rows
//! (interval, Jacobian, implicit, scheme).
//!
//! The reference is the finest discretisation: a DEM step a quarter of the
//! scene's (half with `--quick`) and a coupling interval of one DEM step,
//! serial, with the scene's models and radius. Errors are |m − m_ref| / |m_ref| for peak deceleration and impact
//! duration; for the rebound velocity the denominator is floored at 1 % of
//! the impact speed (a rebound near zero would make any change infinite);
//! the waveform error is ‖a − a_ref‖₂ / ‖a_ref‖₂ on the reference's time
//! grid (the variant's deceleration interpolated linearly).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use cosim_scene::{CohesionModel, ContactModel, RollingModel, Scene, Scheme, SizeDistribution};
use serde::Serialize;

use crate::plot;
use crate::sweep::{csv_field, csv_number, variant_dir_name, VariantResult};

/// The paper's JKR surface energy (Table 1) [J/m²], used to switch cohesion
/// on in a scene that sets none.
pub const PAPER_SURFACE_ENERGY: f64 = 0.8;

/// Packing variants: the scene's target packing fraction ± this.
pub const PACKING_STEP: f64 = 0.02;
/// Packing targets studied when the scene sets none (its bed then settles
/// near random loose packing, ≈0.55).
pub const UNSET_PACKING_TARGETS: [f64; 2] = [0.56, 0.60];

/// One setting of the study.
#[derive(Clone, Debug)]
pub struct Setting {
    /// Which knob it turns (`reference`, `baseline`, `dem_step`, ...).
    pub knob: &'static str,
    /// Short label, also the folder name.
    pub label: String,
    pub overrides: Vec<(String, String)>,
}

/// Linear stiffness equivalent to the scene's particle–particle Hertz
/// contact at the impact speed v: the stiffness that stores the same energy
/// at the same peak overlap. Hertz with E* = E/(2(1−ν²)), R* = r/2 and
/// m* = m_p/2 reaches δ_max = (15 m* v² / (16 E* √R*))^(2/5) and stores
/// (8/15) E* √R* δ_max^(5/2); equating with ½ k_n δ_max² gives
/// k_n = (16/15) E* √R* δ_max^(1/2). The tangential stiffness takes
/// Mindlin's ratio k_t/k_n = 2(1−ν)/(2−ν). Returns (k_n, k_t) [N/m].
pub fn linear_stiffness(scene: &Scene, v: f64) -> Option<(f64, f64)> {
    let p = scene.particles.as_ref()?;
    let mat = scene.material(&p.material)?;
    let r = match &p.size {
        SizeDistribution::Mono { radius } => *radius,
        SizeDistribution::Uniform { min, max } => 0.5 * (min + max),
        SizeDistribution::Discrete { radii, fractions } => {
            radii.iter().zip(fractions).map(|(r, f)| r * f).sum()
        }
        SizeDistribution::Sieve { .. } => {
            0.5 * cosim_scene::validate::sieve_curve::number_mean_diameter_power(&p.size, 1.0)?
        }
    };
    let nu = mat.poisson;
    let e = 2.0 * mat.shear_modulus * (1.0 + nu);
    let e_star = e / (2.0 * (1.0 - nu * nu));
    let r_star = 0.5 * r;
    let m_star = 0.5 * mat.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let delta = (15.0 * m_star * v * v / (16.0 * e_star * r_star.sqrt())).powf(0.4);
    let kn = 16.0 / 15.0 * e_star * r_star.sqrt() * delta.sqrt();
    let kt = kn * 2.0 * (1.0 - nu) / (2.0 - nu);
    (kn.is_finite() && kn > 0.0).then_some((kn, kt))
}

/// Coupling intervals of the interface-Jacobian and implicit rows \[s\]
/// (those that are a whole number of the scene's DEM steps).
pub const JACOBIAN_INTERVALS: [f64; 4] = [4e-5, 2e-4, 4e-4, 1e-3];

/// Those of `--quick`.
pub const QUICK_JACOBIAN_INTERVALS: [f64; 2] = [2e-4, 1e-3];

/// The accelerations of the implicit rows (`coupling.implicit.acceleration`).
pub const IMPLICIT_ACCELERATIONS: [&str; 3] = ["constant", "aitken", "iqn_ils"];

/// The knobs `--coupling-only` keeps.
pub const COUPLING_KNOBS: [&str; 6] = [
    "reference",
    "baseline",
    "coupling_interval",
    "interface_jacobian",
    "implicit",
    "scheme",
];

fn set(k: &str, v: impl ToString) -> (String, String) {
    (k.to_string(), v.to_string())
}

/// The settings of the study for a scene: the reference first, then the
/// baseline, then one variant per knob value. `quick` keeps one or two per
/// knob.
pub fn settings(scene: &Scene, quick: bool) -> Result<Vec<Setting>, String> {
    let dem = scene
        .dem
        .as_ref()
        .ok_or("a study needs a scene with [dem]")?;
    scene
        .bodies
        .iter()
        .find(|b| b.shape.is_some())
        .ok_or("a study needs a body with a contact shape")?;
    let n0 = scene
        .dem_steps_per_interval()
        .ok_or("coupling.interval is not a whole number of DEM steps")?;
    let dt = dem.dt;
    let interval = scene.coupling.interval;
    let (report, _) = cosim_dem_server::time_step_report(scene)?;
    let t_r = report.rayleigh_dt;
    let mut out = Vec::new();
    let dt_ref = dt / if quick { 2.0 } else { 4.0 };
    out.push(Setting {
        knob: "reference",
        label: format!("reference dt={:.3}T_R interval=dt", dt_ref / t_r),
        overrides: vec![
            set("dem.dt", dt_ref),
            set("coupling.interval", dt_ref),
            set("coupling.scheme", "serial"),
        ],
    });
    out.push(Setting {
        knob: "baseline",
        label: "baseline".into(),
        overrides: Vec::new(),
    });
    let step_counts: Vec<u64> = if quick {
        vec![1, 2 * n0]
    } else {
        vec![1, 2, 2 * n0, 4 * n0]
    };
    let mut seen = vec![n0];
    for n in step_counts {
        if seen.contains(&n) {
            continue;
        }
        seen.push(n);
        let d = interval / n as f64;
        out.push(Setting {
            knob: "dem_step",
            label: format!("dem dt={:.4}T_R", d / t_r),
            overrides: vec![set("dem.dt", d)],
        });
    }
    let paper_m = (1e-3 / dt).round().max(1.0) as u64;
    // The intervals of the Jacobian rows that are whole numbers of DEM steps.
    let intervals: &[f64] = if quick {
        &QUICK_JACOBIAN_INTERVALS
    } else {
        &JACOBIAN_INTERVALS
    };
    let jacobian_m: Vec<u64> = intervals
        .iter()
        .map(|i| (i / dt).round().max(1.0) as u64)
        .filter(|&m| {
            intervals
                .iter()
                .any(|i| (m as f64 * dt - i).abs() <= 1e-9 * i)
        })
        .collect();
    let mut multiples: Vec<u64> = if quick {
        vec![1, paper_m]
    } else {
        vec![1, 2, 10, 20, paper_m]
    };
    multiples.extend(&jacobian_m);
    multiples.retain(|&m| m != n0 && m as f64 * dt <= 1e-3 * (1.0 + 1e-9));
    multiples.sort_unstable();
    multiples.dedup();
    for m in multiples {
        out.push(Setting {
            knob: "coupling_interval",
            label: format!("interval={:.1e}s ({m} dt)", m as f64 * dt),
            overrides: vec![set("coupling.interval", m as f64 * dt)],
        });
    }
    if let Some(SizeDistribution::Mono { radius }) = scene.particles.as_ref().map(|p| &p.size) {
        let factors: &[f64] = if quick { &[1.5] } else { &[1.25, 1.5] };
        for f in factors {
            out.push(Setting {
                knob: "particle_radius",
                label: format!("radius={:.4}m", radius * f),
                overrides: vec![set("particles.radius", radius * f)],
            });
        }
    }
    // A scene that fixes its settle friction has no packing target to vary
    // (the two exclude each other); it gets no packing rows.
    if let Some(bed) = scene.bed.as_ref().filter(|b| b.settle_friction.is_none()) {
        let targets: Vec<f64> = match bed.target_packing_fraction {
            Some(phi) if quick => vec![phi + PACKING_STEP],
            Some(phi) => vec![phi - PACKING_STEP, phi + PACKING_STEP],
            None if quick => vec![UNSET_PACKING_TARGETS[1]],
            None => UNSET_PACKING_TARGETS.to_vec(),
        };
        for phi in targets {
            out.push(Setting {
                knob: "packing",
                label: format!("packing={phi:.3}"),
                overrides: vec![set("bed.target_packing_fraction", format!("{phi:.4}"))],
            });
        }
    }
    if let Some(bed) = scene.bed.as_ref().filter(|b| b.run_footprint.is_none()) {
        let axis = scene.bodies.iter().find(|b| b.shape.is_some()).map_or(
            [0, 1].map(|k| 0.5 * (bed.container_min[k] + bed.container_max[k])),
            |b| [b.position[0], b.position[1]],
        );
        let fractions: &[f64] = if quick { &[0.5] } else { &[0.5, 2.0 / 3.0] };
        for f in fractions {
            let (mut lo, mut hi) = ([0.0; 2], [0.0; 2]);
            for k in 0..2 {
                let (a, b) = (bed.container_min[k], bed.container_max[k]);
                let half = 0.5 * f * (b - a);
                let centre = axis[k].clamp(a + half, b - half);
                (lo[k], hi[k]) = (centre - half, centre + half);
            }
            out.push(Setting {
                knob: "domain",
                label: format!("footprint={:.3}x{:.3}m", hi[0] - lo[0], hi[1] - lo[1]),
                overrides: vec![set(
                    "bed.run_footprint",
                    format!("[[{}, {}], [{}, {}]]", lo[0], lo[1], hi[0], hi[1]),
                )],
            });
        }
    }
    match dem.contact_model {
        ContactModel::HertzMindlin => {
            let (kn, kt) = linear_stiffness(scene, report.v_impact)
                .ok_or("cannot derive the linear stiffness from the particle material")?;
            out.push(Setting {
                knob: "contact_model",
                label: "contact=linear".into(),
                overrides: vec![
                    set("dem.contact_model", "linear"),
                    set("dem.linear", format!("{{ kn = {kn:e}, kt = {kt:e} }}")),
                ],
            });
        }
        ContactModel::Linear => out.push(Setting {
            knob: "contact_model",
            label: "contact=hertz_mindlin".into(),
            overrides: vec![set("dem.contact_model", "hertz_mindlin")],
        }),
    }
    out.push(match dem.rolling {
        RollingModel::None => Setting {
            knob: "rolling",
            label: "rolling=on".into(),
            overrides: vec![set("dem.rolling", "constant_torque")],
        },
        _ => Setting {
            knob: "rolling",
            label: "rolling=off".into(),
            overrides: vec![set("dem.rolling", "none")],
        },
    });
    out.push(match dem.cohesion {
        CohesionModel::None => {
            let mut o = vec![set("dem.cohesion", "jkr")];
            let gamma = scene
                .particles
                .as_ref()
                .and_then(|p| scene.interaction(&p.material, &p.material))
                .map(|i| i.surface_energy)
                .unwrap_or(0.0);
            if gamma <= 0.0 {
                o.push(set("surface_energy", PAPER_SURFACE_ENERGY));
            }
            Setting {
                knob: "cohesion",
                label: "jkr=on".into(),
                overrides: o,
            }
        }
        CohesionModel::Jkr => Setting {
            knob: "cohesion",
            label: "jkr=off".into(),
            overrides: vec![set("dem.cohesion", "none")],
        },
    });
    for &m in &jacobian_m {
        let i = m as f64 * dt;
        let mut overrides = vec![
            set("coupling.interval", i),
            set("coupling.interface_jacobian", true),
        ];
        if scene.coupling.scheme != Scheme::Serial {
            overrides.push(set("coupling.scheme", "serial"));
        }
        out.push(Setting {
            knob: "interface_jacobian",
            label: format!("interval={i:.1e}s ({m} dt) serial+Jacobian"),
            overrides,
        });
    }
    for &m in &jacobian_m {
        let i = m as f64 * dt;
        for acceleration in IMPLICIT_ACCELERATIONS {
            if quick && (acceleration != "iqn_ils" || m != paper_m) {
                continue;
            }
            out.push(Setting {
                knob: "implicit",
                label: format!("interval={i:.1e}s ({m} dt) implicit {acceleration}"),
                overrides: vec![
                    set("coupling.interval", i),
                    set("coupling.scheme", "implicit"),
                    set(
                        "coupling.implicit",
                        format!("{{ acceleration = \"{acceleration}\" }}"),
                    ),
                ],
            });
        }
    }
    if !quick {
        out.extend(crate::study_shapes::shape_settings(scene));
    }
    out.push(match scene.coupling.scheme {
        Scheme::Serial | Scheme::Implicit => Setting {
            knob: "scheme",
            label: "scheme=parallel".into(),
            overrides: vec![set("coupling.scheme", "parallel")],
        },
        Scheme::Parallel => Setting {
            knob: "scheme",
            label: "scheme=serial".into(),
            overrides: vec![set("coupling.scheme", "serial")],
        },
    });
    Ok(out)
}

/// One setting per preset of the scene file (`[presets.NAME]`), so the
/// presets' cost and error sit in the same table as the knobs'.
fn preset_settings(scene_path: &Path) -> Result<Vec<Setting>, String> {
    use cosim_scene::presets::{preset_names, preset_overrides};
    let names = preset_names(scene_path).map_err(|e| e.to_string())?;
    names
        .into_iter()
        .map(|name| {
            Ok(Setting {
                knob: "preset",
                label: format!("preset={name}"),
                overrides: preset_overrides(scene_path, &name).map_err(|e| e.to_string())?,
            })
        })
        .collect()
}

/// A completed earlier run of exactly this scene in `dir` (same resolved
/// scene), so a study run again into the same folder (stopped part-way, or
/// with presets added) repeats nothing it has.
fn completed_before(scene: &Scene, scene_path: &Path, dir: &Path) -> Option<VariantResult> {
    let resolved = std::fs::read(dir.join("scene.resolved.json")).ok()?;
    let mut scene = scene.clone();
    scene.absolutize_paths(scene_path.parent().unwrap_or(Path::new(".")));
    if resolved != scene.to_resolved_json() {
        return None;
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).ok()?).ok()?;
    (summary["status"] == "completed").then(|| VariantResult {
        dir: dir.to_path_buf(),
        status: "completed".into(),
        error: None,
        wall_time_s: summary["wall_time_s"].as_f64().unwrap_or(f64::NAN),
        summary: Some(summary),
    })
}

/// Relative L2 distance of curve `a` from `reference`, `a` interpolated
/// linearly at the reference's times (held constant past its ends).
pub fn waveform_error(a: &[(f64, f64)], reference: &[(f64, f64)]) -> Option<f64> {
    if a.is_empty() || reference.is_empty() {
        return None;
    }
    let at = |t: f64| {
        let i = a.partition_point(|p| p.0 < t);
        if i == 0 {
            a[0].1
        } else if i >= a.len() {
            a[a.len() - 1].1
        } else {
            let (t0, y0) = a[i - 1];
            let (t1, y1) = a[i];
            if t1 > t0 {
                y0 + (y1 - y0) * (t - t0) / (t1 - t0)
            } else {
                y1
            }
        }
    };
    let (num, den) = reference.iter().fold((0.0, 0.0), |(n, d), &(t, y)| {
        let e = at(t) - y;
        (n + e * e, d + y * y)
    });
    (den > 0.0).then(|| (num / den).sqrt())
}

/// One row of the study table.
#[derive(Clone, Debug, Serialize)]
struct Row {
    setting: String,
    knob: String,
    overrides: String,
    status: String,
    wall_time_s: Option<f64>,
    err_peak_deceleration: Option<f64>,
    err_waveform: Option<f64>,
    err_rebound_velocity: Option<f64>,
    err_impact_duration: Option<f64>,
    max_error: Option<f64>,
    peak_deceleration_g: Option<f64>,
    rebound_velocity_m_s: Option<f64>,
    impact_duration_s: Option<f64>,
    /// Scheme `implicit`: runs per coupling interval, on average.
    coupling_iterations_mean: Option<f64>,
    error: Option<String>,
    /// With `--seeds`: per metric the ensemble's n, mean, sd and interval.
    #[serde(skip_serializing_if = "Option::is_none")]
    statistics: Option<serde_json::Map<String, serde_json::Value>>,
    /// With `--seeds`: seeds completed.
    #[serde(skip_serializing_if = "Option::is_none")]
    seeds_completed: Option<usize>,
    /// With `--seeds`: the metrics whose interval does not overlap the
    /// reference's.
    #[serde(skip_serializing_if = "Option::is_none")]
    resolved_from_reference: Option<String>,
    /// With `--seeds`: the sd and interval cells of each of [`STUDY_METRICS`].
    #[serde(skip)]
    spread_cells: Vec<[String; 3]>,
}

/// The metrics the study tabulates (its errors are of these and the
/// waveform).
const STUDY_METRICS: [&str; 3] = [
    "peak_deceleration_g",
    "rebound_velocity_m_s",
    "impact_duration_s",
];

fn rel(a: Option<f64>, b: Option<f64>, floor: f64) -> Option<f64> {
    let (a, b) = (a?, b?);
    Some((a - b).abs() / b.abs().max(floor).max(f64::MIN_POSITIVE))
}

/// `cosim study`: exit 0 when the table was written (with the reference
/// completed), 1 when the reference run failed or the study was stopped,
/// 2 when the scene is refused. With `--emit-slurm` it writes the job
/// array and runs nothing.
///
/// `base` overrides (a preset's) apply to the scene and every setting.
pub fn study_command(
    scene_path: &Path,
    base: &[(String, String)],
    output: Option<PathBuf>,
    quick: bool,
    presets_only: bool,
    coupling_only: bool,
    exec: &crate::variant_jobs::Execution,
) -> ExitCode {
    let scene = match cosim_scene::load_with_overrides(scene_path, base) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let settings = match settings(&scene, quick).and_then(|mut s| {
        if presets_only {
            s.retain(|x| x.knob == "reference");
        }
        if coupling_only {
            s.retain(|x| COUPLING_KNOBS.contains(&x.knob));
            return Ok(s);
        }
        s.extend(preset_settings(scene_path)?);
        Ok(s)
    }) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {}: {e}", scene_path.display());
            return ExitCode::from(2);
        }
    };
    let seeds = match crate::variant_jobs::seeds_for(&scene, scene_path, exec) {
        Ok(s) => s,
        Err(code) => return code,
    };
    let threads = crate::variant_jobs::threads_for(exec);
    let jobs: Vec<crate::plan::Job> = settings
        .iter()
        .map(|s| {
            let mut overrides: Vec<(String, String)> =
                base.iter().chain(&s.overrides).cloned().collect();
            overrides.extend(crate::variant_jobs::dem_threads(
                scene_path, &overrides, threads,
            ));
            let refused = cosim_scene::load_with_overrides(scene_path, &overrides)
                .err()
                .map(|e| e.to_string());
            crate::plan::Job {
                label: s.label.clone(),
                group: s.knob.to_string(),
                value: s
                    .overrides
                    .iter()
                    .map(|(k, v)| format!("{k}={v}"))
                    .collect::<Vec<_>>()
                    .join(" "),
                folder: variant_dir_name(&s.label, "")
                    .trim_end_matches('=')
                    .to_string(),
                overrides,
                refused,
            }
        })
        .collect();
    let plan = crate::plan::Plan {
        command: "study".into(),
        scene: crate::plan::absolute(scene_path),
        base: base.to_vec(),
        params: Vec::new(),
        seeds,
        jobs,
    };
    let folder = exec.emit_slurm.clone().or(output);
    let (dir, _lock) =
        match crate::output_folder::take_for_children(folder, &format!("{}-study", scene.name)) {
            Ok(taken) => taken,
            Err(code) => return code,
        };
    if exec.emit_slurm.is_some() {
        return crate::slurm::emit_command(&dir, &plan, &scene.name, exec);
    }
    if let Err(e) = plan.write(&dir) {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    crate::interrupt::install();
    let total = plan.jobs.len();
    let mut results: Vec<Option<VariantResult>> = vec![None; total];
    // A setting run before into this folder, of the same resolved scene,
    // is reused (not with --seeds: an ensemble's folder holds no scene).
    for (i, job) in plan.jobs.iter().enumerate() {
        if plan.seeds.is_some() || job.refused.is_some() {
            continue;
        }
        let vdir = dir.join(&job.folder);
        let reused = cosim_scene::load_with_overrides(scene_path, &job.overrides)
            .ok()
            .and_then(|sc| completed_before(&sc, scene_path, &vdir));
        if let Some(r) = reused {
            eprintln!(
                "[{}/{total}] {}: completed before in {}: reused",
                i + 1,
                job.label,
                vdir.display()
            );
            results[i] = Some(r);
        }
    }
    let report = |i: usize, r: &VariantResult| crate::variant_jobs::report(&plan.jobs[i].label, r);
    // The reference first and alone: without it no error can be computed.
    if results[0].is_none() {
        results[0] = crate::variant_jobs::run(&plan, &dir, &[0], 1, &report).pop();
    }
    let reference = results[0].as_ref().expect("the reference ran");
    if reference.status != "completed" {
        eprintln!(
            "error: the reference run did not complete: {}",
            reference.error.as_deref().unwrap_or("?")
        );
        return ExitCode::FAILURE;
    }
    let picked: Vec<usize> = (1..total).filter(|&i| results[i].is_none()).collect();
    let ran = crate::variant_jobs::run(&plan, &dir, &picked, exec.jobs, &report);
    for (i, r) in picked.into_iter().zip(ran) {
        results[i] = Some(r);
    }
    let results: Vec<VariantResult> = results
        .into_iter()
        .map(|r| r.expect("every setting ran"))
        .collect();
    let code = tabulate(&dir, &plan, &results, &scene);
    crate::variant_jobs::finish(&dir, &plan, &results, "settings", code)
}

/// Writes the study's table and plot from its settings' results (in the
/// plan's order, the reference first); exit 1 when the reference did not
/// complete.
pub(crate) fn tabulate(
    dir: &Path,
    plan: &crate::plan::Plan,
    results: &[VariantResult],
    scene: &Scene,
) -> ExitCode {
    let seeds = plan.seeds.is_some();
    let v0 = scene
        .bodies
        .iter()
        .find(|b| b.shape.is_some())
        .map(|b| b.velocity.iter().map(|x| x * x).sum::<f64>().sqrt())
        .unwrap_or(0.0);
    let curve_of = |job: &crate::plan::Job, r: &VariantResult| {
        cosim_scene::load_with_overrides(&plan.scene, &job.overrides)
            .ok()
            .and_then(|sc| crate::variant_stats::curve(&sc, r, seeds))
    };
    let rr = &results[0];
    if rr.status != "completed" {
        eprintln!(
            "error: the reference run ({}) did not complete: {}",
            plan.jobs[0].label,
            rr.error.as_deref().unwrap_or("?")
        );
        return ExitCode::FAILURE;
    }
    let rc = curve_of(&plan.jobs[0], rr).unwrap_or_default();
    let mut rows = Vec::new();
    for (job, r) in plan.jobs.iter().zip(results) {
        let is_reference = job.group == "reference";
        let curve = curve_of(job, r);
        // The reference against itself: exactly zero, not rounding noise.
        let completed = r.status == "completed" && !is_reference;
        let e_peak = rel(
            r.metric("peak_deceleration_g"),
            rr.metric("peak_deceleration_g"),
            0.0,
        )
        .filter(|_| completed);
        let e_wave = curve
            .as_ref()
            .and_then(|c| waveform_error(c, &rc))
            .filter(|_| completed);
        let e_reb = rel(
            r.metric("rebound_velocity_m_s"),
            rr.metric("rebound_velocity_m_s"),
            0.01 * v0,
        )
        .filter(|_| completed);
        let e_dur = rel(
            r.metric("impact_duration_s"),
            rr.metric("impact_duration_s"),
            0.0,
        )
        .filter(|_| completed);
        let errs = if is_reference {
            [Some(0.0); 4]
        } else {
            [e_peak, e_wave, e_reb, e_dur]
        };
        let [e_peak, e_wave, e_reb, e_dur] = errs;
        let max_error = errs
            .iter()
            .all(Option::is_some)
            .then(|| errs.iter().flatten().fold(0.0f64, |a, &b| a.max(b)));
        rows.push(Row {
            setting: job.label.clone(),
            knob: job.group.clone(),
            overrides: job.value.clone(),
            status: r.status.clone(),
            wall_time_s: Some(r.wall_time_s).filter(|w| w.is_finite()),
            err_peak_deceleration: e_peak,
            err_waveform: e_wave,
            err_rebound_velocity: e_reb,
            err_impact_duration: e_dur,
            max_error,
            peak_deceleration_g: r.metric("peak_deceleration_g"),
            rebound_velocity_m_s: r.metric("rebound_velocity_m_s"),
            impact_duration_s: r.metric("impact_duration_s"),
            coupling_iterations_mean: r.metric("coupling_iterations_mean"),
            error: r.error.clone(),
            statistics: seeds
                .then(|| crate::variant_stats::statistics_json(r, &STUDY_METRICS))
                .flatten(),
            seeds_completed: seeds
                .then(|| crate::variant_stats::seeds_completed(r))
                .flatten(),
            resolved_from_reference: seeds
                .then(|| crate::variant_stats::resolved_list(rr, r, &STUDY_METRICS)),
            spread_cells: if seeds {
                STUDY_METRICS
                    .iter()
                    .map(|m| crate::variant_stats::cells(r, m))
                    .collect()
            } else {
                Vec::new()
            },
        });
    }
    if let Err(e) = write_tables(dir, &rows, seeds) {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    let points: Vec<(String, f64, f64)> = rows
        .iter()
        .filter_map(|r| Some((r.setting.clone(), r.wall_time_s?, r.max_error?)))
        .collect();
    if let Err(e) = plot::wall_vs_error_png(
        &dir.join("study.png"),
        &format!(
            "{}: wall time against error (vs the finest run)",
            scene.name
        ),
        &points,
    ) {
        eprintln!("warning: study.png: {e}");
    }
    println!(
        "study: {}/{} settings completed; table {} and plot {}",
        rows.iter().filter(|r| r.status == "completed").count(),
        rows.len(),
        dir.join("study.csv").display(),
        dir.join("study.png").display()
    );
    ExitCode::SUCCESS
}

fn write_tables(dir: &Path, rows: &[Row], seeds: bool) -> Result<(), crate::output::WriteError> {
    let mut csv = String::from(
        "setting,knob,overrides,status,wall_time_s,err_peak_deceleration,err_waveform,\
         err_rebound_velocity,err_impact_duration,max_error",
    );
    for m in STUDY_METRICS {
        csv.push(',');
        csv.push_str(m);
        if seeds {
            for h in crate::variant_stats::header(m) {
                csv.push(',');
                csv.push_str(&h);
            }
        }
    }
    if seeds {
        csv.push_str(",seeds_completed,resolved_from_reference");
    }
    csv.push_str(",coupling_iterations_mean,error\n");
    for r in rows {
        let mut cells = vec![
            csv_field(&r.setting),
            csv_field(&r.knob),
            csv_field(&r.overrides),
            csv_field(&r.status),
            csv_number(r.wall_time_s),
            csv_number(r.err_peak_deceleration),
            csv_number(r.err_waveform),
            csv_number(r.err_rebound_velocity),
            csv_number(r.err_impact_duration),
            csv_number(r.max_error),
        ];
        let means = [
            r.peak_deceleration_g,
            r.rebound_velocity_m_s,
            r.impact_duration_s,
        ];
        for (k, mean) in means.iter().enumerate() {
            cells.push(csv_number(*mean));
            if let Some(spread) = r.spread_cells.get(k) {
                cells.extend(spread.iter().cloned());
            }
        }
        if seeds {
            cells.push(r.seeds_completed.map(|n| n.to_string()).unwrap_or_default());
            cells.push(csv_field(
                r.resolved_from_reference.as_deref().unwrap_or(""),
            ));
        }
        cells.push(csv_number(r.coupling_iterations_mean));
        cells.push(csv_field(r.error.as_deref().unwrap_or("")));
        csv.push_str(&cells.join(","));
        csv.push('\n');
    }
    crate::atomic_file::write(&dir.join("study.csv"), csv.as_bytes())?;
    let json = serde_json::to_string_pretty(rows).expect("json");
    crate::atomic_file::write(&dir.join("study.json"), format!("{json}\n").as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waveform_error_is_zero_for_the_same_curve_and_scales() {
        let c: Vec<(f64, f64)> = (0..50).map(|i| (i as f64, (i as f64).sin())).collect();
        assert!(waveform_error(&c, &c).unwrap() < 1e-12);
        let half: Vec<(f64, f64)> = c.iter().map(|&(t, y)| (t, 0.5 * y)).collect();
        assert!((waveform_error(&half, &c).unwrap() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn linear_stiffness_matches_hertz_energy_at_peak_overlap() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sphere_drop_small.toml");
        let s = cosim_scene::load(&path).unwrap();
        let v = 2.0;
        let (kn, kt) = linear_stiffness(&s, v).unwrap();
        let m = &s.materials[0];
        let r: f64 = 0.005;
        let nu = m.poisson;
        let e_star = 2.0 * m.shear_modulus * (1.0 + nu) / (2.0 * (1.0 - nu * nu));
        let m_star = 0.5 * m.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        // The linear spring with the same peak overlap stops the same kinetic energy.
        let delta = (2.0 * 0.5 * m_star * v * v / kn).sqrt();
        let hertz_energy = 8.0 / 15.0 * e_star * (0.5 * r).sqrt() * delta.powf(2.5);
        assert!((hertz_energy / (0.5 * m_star * v * v) - 1.0).abs() < 1e-9);
        assert!((kt / kn - 2.0 * (1.0 - nu) / (2.0 - nu)).abs() < 1e-12);
    }
}
