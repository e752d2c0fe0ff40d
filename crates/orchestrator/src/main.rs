//! `cosim`: the orchestrator and every user command.

#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod atomic_file;
mod bed_grading;
mod bed_progress;
mod calibrate;
mod calibration_param;
mod calibration_target;
mod capped_log;
mod checkpoint;
mod children;
mod collect;
mod conformance;
mod covariance;
mod ensemble;
mod huge_pages;
mod interface_acceleration;
mod interrupt;
mod iqn_ils;
mod liggghts_input;
mod liggghts_log;
mod lockstep;
mod memory_budget;
mod metrics;
mod output;
mod output_folder;
mod plan;
mod plot;
mod progress;
mod record;
mod resume;
mod seeds;
mod slurm;
mod stale_scratch;
mod stats;
mod study;
mod study_shapes;
mod sweep;
mod variant_jobs;
mod variant_stats;
mod versus;
mod wheel_curve;
mod wheel_figures;

#[derive(Parser)]
#[command(
    name = "cosim",
    version,
    about = "Co-simulation of rigid bodies and granular soil (DEM + multibody)"
)]
struct Cli {
    /// More console logging (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum BenchTarget {
    /// Time DEM stepping alone on a settled bed of the flagship soil
    /// (Hertz–Mindlin + tangential history + constant-torque rolling, dt 5e-5 s).
    /// The last line printed is one JSON object.
    Dem {
        #[arg(long, default_value_t = 10_000, value_parser = at_least_one)]
        particles: usize,
        #[arg(long, default_value_t = 1)]
        threads: usize,
        #[arg(long, default_value_t = 200, value_parser = at_least_one)]
        steps: usize,
        /// Steps per wavefront group on one thread (1: none; default: 8
        /// where the DEM state is 32 MiB or more, else none).
        #[arg(long)]
        group_steps: Option<usize>,
        /// Folder of cached beds.
        #[arg(long, default_value = ".beds")]
        cache: PathBuf,
        /// Also step the same bed in another code and print both figures,
        /// their ratio and both beds' contacts per particle (LIGGGHTS:
        /// Debian's `liggghts`; on T threads it runs under `mpirun -np T`).
        #[arg(long, value_enum)]
        versus: Option<versus::Peer>,
    },
}

/// How a sweep or study runs its variants.
#[derive(clap::Args)]
struct SpreadArgs {
    /// Variants run at once (each its own `cosim run`; DEM threads per
    /// variant = cores / N unless the scene or a preset sets `dem.threads`).
    #[arg(long, default_value_t = 1, value_parser = at_least_one_job)]
    jobs: usize,
    /// Run each variant as an ensemble over these bed seeds (`1..5` or
    /// `1,4,7`): rows give the mean, sd and 95 % interval of each metric.
    #[arg(long, value_name = "SEEDS", allow_hyphen_values = true)]
    seeds: Option<String>,
    /// Run nothing: write the variant scenes, the plan and a Slurm
    /// job-array script `job.slurm` into DIR (then `cosim collect DIR`).
    #[arg(long, value_name = "DIR", conflicts_with = "output")]
    emit_slurm: Option<PathBuf>,
    /// CPUs of each Slurm task, and the DEM threads of its run unless the
    /// scene sets them (default: the scene's `dem.threads`).
    #[arg(long, value_name = "N", requires = "emit_slurm", value_parser = at_least_one_job)]
    cpus_per_task: Option<usize>,
}

impl SpreadArgs {
    fn execution(self) -> variant_jobs::Execution {
        variant_jobs::Execution {
            jobs: self.jobs,
            seeds: self.seeds,
            emit_slurm: self.emit_slurm,
            cpus_per_task: self.cpus_per_task,
        }
    }
}

/// A count of jobs or CPUs: one or more.
fn at_least_one_job(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

/// A count of one or more: a benchmark of no particles or no steps
/// measures nothing (and its time per particle-step would be 0/0).
fn at_least_one(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(0) => Err("must be at least 1: a benchmark of none measures nothing".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene: spawn the servers, step them in lock-step, write results
    /// (once per bed seed with `--seeds` or a scene's `[ensemble]` table).
    Run {
        scene: PathBuf,
        /// Output folder (default a new runs/`<scene>`-`<timestamp>`/); must
        /// be empty or new, and is locked while the run lives.
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Clear the output folder of an earlier run first (after locking it).
        #[arg(long)]
        overwrite: bool,
        /// Override a scene key before loading: `--set coupling.interval=2e-4`,
        /// `--set restitution=0.9` (repeatable; aliases in the README).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Apply the scene's `[presets.NAME]` overrides first (e.g. `fast`,
        /// `balanced`, `accurate`); `--set` keys win over them.
        #[arg(long)]
        preset: Option<String>,
        /// An ensemble over bed realisations: one run per `bed.seed`, given
        /// as a range (`1..5`, both ends included) or a list (`1,4,7`);
        /// replaces the scene's `[ensemble] seeds`. Writes per-seed folders,
        /// `ensemble.csv`, `summary.json` (mean, sd, 95 % interval) and a plot.
        #[arg(
            long,
            value_name = "SEEDS",
            conflicts_with = "single",
            allow_hyphen_values = true
        )]
        seeds: Option<String>,
        /// One run with the scene's `bed.seed`, even when the scene has an
        /// `[ensemble]` table.
        #[arg(long)]
        single: bool,
        /// Run the DEM server as N MPI ranks (sets `dem.ranks`; needs a
        /// cosim built with `--features mpi`).
        #[arg(long, value_name = "N")]
        dem_ranks: Option<usize>,
    },
    /// Continue a killed run from its last checkpoint (its scene needs a
    /// `[checkpoint]` section); outputs are as if never interrupted. Refused
    /// while the run's process still holds the folder's lock.
    Resume {
        /// The run's output folder.
        output: PathBuf,
    },
    /// Sensitivity sweep: run the scene once per value of each parameter
    /// (one parameter at a time), then tabulate and plot the impact metrics.
    Sweep {
        scene: PathBuf,
        /// `KEY=V1,V2,...` (repeatable), e.g. `particles.radius=15e-3,20e-3`.
        #[arg(long, required = true, value_name = "KEY=V1,V2,...")]
        param: Vec<String>,
        /// Output folder (default runs/`<scene>`-sweep-`<timestamp>`/).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Sweep from the scene with its `[presets.NAME]` applied.
        #[arg(long)]
        preset: Option<String>,
        #[command(flatten)]
        spread: SpreadArgs,
    },
    /// Speed–accuracy map: wall time and metric errors against the finest run
    /// for DEM step, coupling interval, radius, contact models and scheme.
    Study {
        scene: PathBuf,
        /// Output folder (default runs/`<scene>`-study-`<timestamp>`/).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Fewer settings (one or two per knob).
        #[arg(long)]
        quick: bool,
        /// Only the reference and the scene's presets (e.g. after editing
        /// the presets; settings already run in the folder are reused).
        #[arg(long)]
        presets_only: bool,
        /// Only the reference, the baseline and the coupling rows
        /// (interval, interface Jacobian, implicit, scheme).
        #[arg(long, conflicts_with = "presets_only")]
        coupling_only: bool,
        /// Study the scene with its `[presets.NAME]` applied.
        #[arg(long)]
        preset: Option<String>,
        #[command(flatten)]
        spread: SpreadArgs,
    },
    /// Build a sweep's or study's tables and plots from its finished runs
    /// (after `--emit-slurm`, or of a stopped sweep); variants without a
    /// finished run are marked `missing` and make the exit status 1.
    Collect {
        /// The sweep's or study's folder (holding its plan.json).
        dir: PathBuf,
    },
    /// Fit scene keys to measured impact metrics: Nelder–Mead on
    /// χ² = Σ((sim − target)/σ)², with a Gauss–Newton 1σ per parameter;
    /// writes evaluations.csv, calibration.json, calibration.png and
    /// calibrated.toml.
    Calibrate {
        scene: PathBuf,
        /// TOML or JSON of metrics as summary.json names them, each
        /// `{ value = V, sigma = S }`.
        #[arg(long, value_name = "FILE")]
        target: PathBuf,
        /// `KEY=LO..HI` (repeatable): a `--set` key and its search range.
        #[arg(long, required = true, value_name = "KEY=LO..HI")]
        param: Vec<String>,
        /// Bed seeds run at every evaluation (`1..3` or `1,4,7`); their
        /// standard error joins σ. Default: one run with the scene's seed.
        #[arg(long, value_name = "SEEDS")]
        seeds: Option<String>,
        /// Most objective evaluations of the search (the uncertainty costs
        /// two more per parameter).
        #[arg(long, default_value_t = 30)]
        evaluations: usize,
        /// Output folder (default runs/`<scene>`-calibrate-`<timestamp>`/).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Calibrate the scene with its `[presets.NAME]` applied.
        #[arg(long)]
        preset: Option<String>,
    },
    /// Check a scene without running it; with `--set` and `--preset`, the
    /// scene exactly as `cosim run` with the same options would run it.
    Validate {
        scene: PathBuf,
        /// Override a scene key before checking, as `cosim run --set` does
        /// (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Apply the scene's `[presets.NAME]` overrides first, as `cosim run
        /// --preset` does; `--set` keys win over them.
        #[arg(long)]
        preset: Option<String>,
    },
    /// Generate (or load from the cache) a scene's settled particle bed.
    Bed { scene: PathBuf },
    /// Benchmarks for users: `cosim bench dem --particles N --threads T`.
    Bench {
        #[command(subcommand)]
        what: BenchTarget,
    },
    /// Scripted conformance checks of a solver process: the kit plays the
    /// orchestrator and the missing peer (see docs/PROTOCOL.md §6).
    Conformance {
        /// The role the solver plays.
        role: conformance::Target,
        /// The solver command (argument vector, no shell), after `--`.
        #[arg(last = true, required = true)]
        command: Vec<String>,
    },
    /// The DEM server (started by `cosim run`).
    #[command(hide = true)]
    DemServer(cosim_protocol::server::ServerArgs),
    /// The multibody server (started by `cosim run`).
    #[command(hide = true)]
    MultibodyServer(cosim_protocol::server::ServerArgs),
    /// Writes stdin, capped, to stdout: a child's log (started by `cosim
    /// run` for each server).
    #[command(hide = true, name = capped_log::SUBCOMMAND)]
    LogPump {
        /// The log file (stdout), named in warnings.
        log: PathBuf,
    },
}

use cosim_scene::presets::command_overrides;

/// Applies every preset of a scene file and checks what it gives, printing
/// one line per preset.
fn check_presets(scene: &std::path::Path) -> Result<(), String> {
    let names = cosim_scene::presets::preset_names(scene).map_err(|e| e.to_string())?;
    for name in names {
        let o = cosim_scene::presets::preset_overrides(scene, &name).map_err(|e| e.to_string())?;
        let s = cosim_scene::load_with_overrides(scene, &o)
            .map_err(|e| format!("preset {name:?}: {e}"))?;
        let base = scene.parent().unwrap_or(std::path::Path::new("."));
        lockstep::preflight(&s, base).map_err(|e| format!("preset {name:?}: {e}"))?;
        println!(
            "preset {name}: valid ({})",
            o.iter()
                .map(|(k, v)| format!("{k}={v}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    huge_pages::reexec_with_huge_pages();
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            scene,
            output,
            overwrite,
            set,
            preset,
            seeds,
            single,
            dem_ranks,
        } => {
            if let Err(e) = interrupt::follow_parent() {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
            match set
                .iter()
                .map(|s| cosim_scene::overrides::split_assignment(s))
                .chain(dem_ranks.map(|n| Ok(("dem.ranks".to_string(), n.to_string()))))
                .collect::<Result<Vec<_>, _>>()
            {
                Ok(set) => match command_overrides(&scene, preset.as_deref(), &set) {
                    Ok(overrides) => {
                        match seeds::seeds_to_run(
                            &scene,
                            seeds.as_deref(),
                            single,
                            &set,
                            &overrides,
                        ) {
                            Ok(None) => lockstep::run_command(
                                &scene,
                                &overrides,
                                output,
                                overwrite,
                                cli.verbose,
                            ),
                            Ok(Some(seeds)) => {
                                ensemble::ensemble_command(&scene, &overrides, &seeds, output)
                            }
                            Err(e) => {
                                eprintln!("error: {e}");
                                ExitCode::from(2)
                            }
                        }
                    }
                    Err(e) => {
                        eprintln!("error: {e}");
                        ExitCode::from(2)
                    }
                },
                Err(e) => {
                    eprintln!("error: --set: {e}");
                    ExitCode::from(2)
                }
            }
        }
        Command::Collect { dir } => collect::collect_command(&dir),
        Command::Resume { output } => resume::resume_command(&output, cli.verbose),
        Command::Sweep {
            scene,
            param,
            output,
            preset,
            spread,
        } => match command_overrides(&scene, preset.as_deref(), &[]) {
            Ok(base) => sweep::sweep_command(&scene, &base, &param, output, &spread.execution()),
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Command::Study {
            scene,
            output,
            quick,
            presets_only,
            coupling_only,
            preset,
            spread,
        } => match command_overrides(&scene, preset.as_deref(), &[]) {
            Ok(base) => study::study_command(
                &scene,
                &base,
                output,
                quick,
                presets_only,
                coupling_only,
                &spread.execution(),
            ),
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Command::Calibrate {
            scene,
            target,
            param,
            seeds,
            evaluations,
            output,
            preset,
        } => match command_overrides(&scene, preset.as_deref(), &[]) {
            Ok(base) => calibrate::calibrate_command(
                &scene,
                &base,
                &param,
                &target,
                seeds.as_deref(),
                evaluations,
                output,
            ),
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Command::Validate { scene, set, preset } => match set
            .iter()
            .map(|s| cosim_scene::overrides::split_assignment(s).map_err(|e| format!("--set: {e}")))
            .collect::<Result<Vec<_>, _>>()
            .and_then(|set| {
                command_overrides(&scene, preset.as_deref(), &set).map_err(|e| e.to_string())
            })
            .and_then(|overrides| {
                cosim_scene::load_with_overrides(&scene, &overrides)
                    .map_err(|e| e.to_string())
                    .map(|s| (s, overrides.is_empty()))
            })
            .and_then(|(s, as_written)| {
                if let Ok((report, _)) = cosim_dem_server::time_step_report(&s) {
                    println!("{}", cosim_dem_server::describe_report(&report));
                }
                if let Some(budget) = memory_budget::MemoryBudget::of(&s) {
                    println!("{}", budget.describe());
                }
                lockstep::preflight(&s, scene.parent().unwrap_or(std::path::Path::new(".")))?;
                if let Some(audit) = lockstep::model_audit(&s)? {
                    for line in audit.lines() {
                        println!("{line}");
                    }
                }
                if as_written {
                    check_presets(&scene)?;
                }
                Ok(s)
            }) {
            Ok(s) => {
                println!(
                    "{}: valid ({} bodies, {} coupling steps of {} s{})",
                    scene.display(),
                    s.bodies.len(),
                    s.coupling_steps(),
                    s.coupling.interval,
                    if s.needs_multibody() {
                        ", multibody process"
                    } else {
                        ", no multibody process"
                    }
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Command::Conformance { role, command } => conformance::run(role, &command),
        Command::Bed { scene } => match cosim_scene::load(&scene)
            .map_err(|e| e.to_string())
            .and_then(|s| {
                let mut bar = bed_progress::BedBar::new();
                let prepared = cosim_dem_server::prepare_bed(&s, &mut bar);
                bar.finish();
                prepared
            }) {
            Ok((_, text)) => {
                println!("{text}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        },
        Command::Bench {
            what:
                BenchTarget::Dem {
                    particles,
                    threads,
                    steps,
                    group_steps,
                    cache,
                    versus: Some(versus::Peer::Liggghts),
                },
        } => {
            let args = versus::VersusArgs {
                particles,
                threads,
                steps,
                group_steps,
                cache,
            };
            match versus::run(&args) {
                Ok(comparison) => {
                    println!("{}", comparison.report());
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Bench {
            what:
                BenchTarget::Dem {
                    particles,
                    threads,
                    steps,
                    group_steps,
                    cache,
                    versus: None,
                },
        } => match cosim_dem::bench::run(particles, threads, steps, group_steps, &cache) {
            Ok(r) => {
                println!(
                    "{}",
                    serde_json::json!({
                        "us_per_particle_step": r.us_per_particle_step,
                        "particles": r.particles,
                        "threads": r.threads,
                        "steps": r.steps,
                        "bytes_per_particle": r.bytes_per_particle,
                        "contacts_per_particle": r.contacts_per_particle,
                        "rebuild_share": r.rebuild_share,
                        "wavefront_groups": r.wavefront_groups.0,
                        "wavefront_rollbacks": r.wavefront_groups.1,
                    })
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        },
        Command::DemServer(args) => server_exit(cosim_dem_server::main(args)),
        Command::MultibodyServer(args) => server_exit(cosim_multibody_server::main(args)),
        Command::LogPump { log } => capped_log::pump_command(&log),
    }
}

fn server_exit(result: Result<(), String>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
