//! `cosim bench dem --versus liggghts`: our bench and LIGGGHTS side by
//! side on the same bed. Ours runs first (`cosim_dem::bench::run`, which
//! settles or loads the bench bed); LIGGGHTS then reads that bed's
//! particles (same positions, radii, velocities) in the same box with the
//! same laws and step ([`crate::liggghts_input`]). Each code takes one
//! untimed step, then the timed steps: ours timed by the bench, LIGGGHTS by
//! the "Loop time of" of its log, so setup is outside both. With more than
//! one thread LIGGGHTS runs under `mpirun -np T`, or is skipped where
//! there is no `mpirun`.

use crate::liggghts_input::{self, InputError, DATA_FILE, SCRIPT_FILE};
use crate::liggghts_log::{self, LogError, LoopTime};
use cosim_dem::bed::{generate_or_load, BedError};
use cosim_dem::bench::{bench_spec, BenchResult};
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// The codes `--versus` compares against.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Peer {
    /// LIGGGHTS 3 (Debian's `liggghts` package).
    Liggghts,
}

/// Names the LIGGGHTS binary goes by: Debian's, and the one its own
/// makefile gives.
pub const LIGGGHTS_NAMES: [&str; 2] = ["liggghts", "lmp_auto"];

/// The log LIGGGHTS writes in the work folder.
const LOG_FILE: &str = "log.liggghts";
/// Its screen output (and errors) in the work folder.
const SCREEN_FILE: &str = "screen.txt";

/// Why a comparison could not be made.
#[derive(Debug, thiserror::Error)]
pub enum VersusError {
    /// No LIGGGHTS binary on PATH.
    #[error(
        "LIGGGHTS is not installed: none of {} is on PATH; install Debian's package \
         `liggghts` (apt-get install liggghts)",
        LIGGGHTS_NAMES.map(|n| format!("`{n}`")).join(", ")
    )]
    NotInstalled,
    /// Our bench (or its bed) failed.
    #[error("cosim bench: {0}")]
    Bench(#[from] BedError),
    /// The bed has no LIGGGHTS counterpart.
    #[error(transparent)]
    Input(#[from] InputError),
    /// Writing the work folder failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// LIGGGHTS (or mpirun) could not be started.
    #[error("could not start {program}: {source}")]
    Start {
        /// The program.
        program: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// LIGGGHTS exited with an error.
    #[error(
        "LIGGGHTS failed ({status}); its input, log and screen output are kept in {dir}:\n{tail}"
    )]
    Failed {
        /// Its exit status.
        status: std::process::ExitStatus,
        /// The work folder.
        dir: PathBuf,
        /// The last lines of its screen output.
        tail: String,
    },
    /// Its log lacks the figures.
    #[error("{log}: {source}")]
    Log {
        /// The log file.
        log: PathBuf,
        /// What is missing.
        source: LogError,
    },
    /// It stepped something other than what it was given.
    #[error("LIGGGHTS timed {found_steps} steps of {found_atoms} atoms on {found_procs} processes, not {steps} of {atoms} on {procs} (log {log})")]
    Mismatch {
        /// Steps it timed.
        found_steps: u64,
        /// Atoms it ended with.
        found_atoms: u64,
        /// Processes it ran on.
        found_procs: usize,
        /// Steps asked for.
        steps: usize,
        /// Particles of the bed.
        atoms: usize,
        /// Processes asked for.
        procs: usize,
        /// The log file.
        log: PathBuf,
    },
}

/// What was asked for.
#[derive(Clone, Debug)]
pub struct VersusArgs {
    /// Particles of the bench bed.
    pub particles: usize,
    /// Our threads, and LIGGGHTS' MPI processes.
    pub threads: usize,
    /// Timed steps.
    pub steps: usize,
    /// Our wavefront group length (`cosim bench dem --group-steps`).
    pub group_steps: Option<usize>,
    /// The bed cache folder.
    pub cache: PathBuf,
}

/// LIGGGHTS' side of a comparison.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PeerResult {
    /// Loop wall time per particle per step \[µs\].
    pub us_per_particle_step: f64,
    /// The timed run as its log reports it.
    pub timed: LoopTime,
    /// Particle–particle contacts per particle at the end, each counted at
    /// both particles (`compute contact/atom`).
    pub coordination_number: f64,
}

/// Both sides of a comparison.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    /// Our bench.
    pub ours: BenchResult,
    /// LIGGGHTS' figures, or why it was not run.
    pub peer: Result<PeerResult, String>,
}

impl Comparison {
    /// LIGGGHTS' time per particle-step over ours (how many times faster
    /// we step), when both ran.
    pub fn ratio(&self) -> Option<f64> {
        self.peer
            .as_ref()
            .ok()
            .map(|p| p.us_per_particle_step / self.ours.us_per_particle_step)
    }

    /// The lines printed for people, then one JSON object.
    pub fn report(&self) -> String {
        let o = &self.ours;
        let plural =
            |n: usize, one: &str, many: &str| format!("{n} {}", if n == 1 { one } else { many });
        let mut s = format!(
            "{} particles, {} timed steps\n{:<24}{:.4} µs/particle-step, {:.3} contacts/particle, {} neighbour rebuilds\n",
            o.particles,
            o.steps,
            format!("cosim, {}:", plural(o.threads, "thread", "threads")),
            o.us_per_particle_step,
            o.coordination_number,
            o.rebuilds,
        );
        match &self.peer {
            Ok(p) => {
                s += &format!(
                    "{:<24}{:.4} µs/particle-step, {:.3} contacts/particle, {} neighbour rebuilds\n",
                    format!("LIGGGHTS, {}:", plural(p.timed.procs, "process", "processes")),
                    p.us_per_particle_step,
                    p.coordination_number,
                    p.timed
                        .neighbour_builds
                        .map_or_else(|| "?".into(), |n| n.to_string()),
                );
                s += &format!(
                    "LIGGGHTS time ÷ cosim time: {:.2}\n",
                    self.ratio().unwrap_or(f64::NAN)
                );
            }
            Err(why) => s += &format!("LIGGGHTS: skipped: {why}\n"),
        }
        s += "(contacts/particle: particle–particle contacts, each counted at both particles)\n";
        let peer = self.peer.as_ref().ok().map(|p| {
            serde_json::json!({
                "us_per_particle_step": p.us_per_particle_step,
                "processes": p.timed.procs,
                "steps": p.timed.steps,
                "loop_seconds": p.timed.seconds,
                "coordination_number": p.coordination_number,
                "neighbour_builds": p.timed.neighbour_builds,
            })
        });
        let json = serde_json::json!({
            "particles": o.particles,
            "steps": o.steps,
            "cosim": {
                "us_per_particle_step": o.us_per_particle_step,
                "threads": o.threads,
                "coordination_number": o.coordination_number,
                "contacts_per_particle": o.contacts_per_particle,
                "rebuilds": o.rebuilds,
            },
            "liggghts": peer,
            "liggghts_skipped": self.peer.as_ref().err(),
            "ratio": self.ratio(),
        });
        s += &json.to_string();
        s
    }
}

/// The first of `names` that is an executable file in a folder of
/// `path_var` (a PATH value), searched folder by folder.
pub fn find_program(names: &[&str], path_var: Option<&OsStr>) -> Option<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let dirs: Vec<PathBuf> = path_var.map(|p| std::env::split_paths(p).collect())?;
    dirs.iter().find_map(|dir| {
        names.iter().map(|n| dir.join(n)).find(|p| {
            std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        })
    })
}

/// Runs the comparison. Looks for LIGGGHTS first, so a missing binary is
/// reported before any bed is settled.
pub fn run(args: &VersusArgs) -> Result<Comparison, VersusError> {
    let path_var = std::env::var_os("PATH");
    let liggghts =
        find_program(&LIGGGHTS_NAMES, path_var.as_deref()).ok_or(VersusError::NotInstalled)?;
    let procs = args.threads.max(1);
    let mpirun = (procs > 1)
        .then(|| find_program(&["mpirun"], path_var.as_deref()))
        .flatten();
    let ours = cosim_dem::bench::run(
        args.particles,
        args.threads,
        args.steps,
        args.group_steps,
        &args.cache,
    )?;
    if procs > 1 && mpirun.is_none() {
        return Ok(Comparison {
            ours,
            peer: Err(format!(
                "{procs} processes need `mpirun` (Debian package openmpi-bin), which is not on PATH"
            )),
        });
    }
    let dir = std::env::temp_dir().join(format!(
        "cosim-versus-{}-{}",
        std::process::id(),
        args.particles
    ));
    let peer = run_liggghts(args, &ours, &liggghts, mpirun.as_deref(), &dir)?;
    // Kept on failure (named in the error); nothing of it is needed now.
    let _ = std::fs::remove_dir_all(&dir);
    Ok(Comparison {
        ours,
        peer: Ok(peer),
    })
}

/// Writes the input into `dir`, runs LIGGGHTS there and reads its log.
fn run_liggghts(
    args: &VersusArgs,
    ours: &BenchResult,
    liggghts: &Path,
    mpirun: Option<&Path>,
    dir: &Path,
) -> Result<PeerResult, VersusError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| VersusError::Io { path, source }
    };
    let spec = bench_spec(args.particles);
    let bed = generate_or_load(&spec, &args.cache)?;
    let script = liggghts_input::script(&spec, ours.skin, args.steps)?;
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    for (name, text) in [
        (SCRIPT_FILE, script),
        (DATA_FILE, liggghts_input::data(&spec, &bed.snapshot)),
    ] {
        std::fs::write(dir.join(name), text).map_err(io(&dir.join(name)))?;
    }
    let screen_path = dir.join(SCREEN_FILE);
    let screen = std::fs::File::create(&screen_path).map_err(io(&screen_path))?;
    let procs = args.threads.max(1);
    let mut cmd = match mpirun {
        Some(mpirun) => {
            let mut c = Command::new(mpirun);
            c.arg("-np").arg(procs.to_string());
            if std::thread::available_parallelism().is_ok_and(|n| procs > n.get()) {
                c.arg("--oversubscribe");
            }
            // Open MPI refuses root unless told twice (CI runs as root).
            c.env("OMPI_ALLOW_RUN_AS_ROOT", "1")
                .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
                .arg(liggghts);
            c
        }
        None => Command::new(liggghts),
    };
    cmd.args(["-in", SCRIPT_FILE, "-log", LOG_FILE])
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(screen.try_clone().map_err(io(&screen_path))?)
        .stderr(screen);
    let program = mpirun.unwrap_or(liggghts).to_path_buf();
    let status = cmd
        .status()
        .map_err(|source| VersusError::Start { program, source })?;
    if !status.success() {
        let text = std::fs::read_to_string(&screen_path).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        return Err(VersusError::Failed {
            status,
            dir: dir.to_path_buf(),
            tail: lines[lines.len().saturating_sub(12)..].join("\n"),
        });
    }
    let log_path = dir.join(LOG_FILE);
    let log_text = std::fs::read_to_string(&log_path).map_err(io(&log_path))?;
    let log = liggghts_log::parse(&log_text).map_err(|source| VersusError::Log {
        log: log_path.clone(),
        source,
    })?;
    let t = log.timed;
    if t.steps != args.steps as u64 || t.atoms != ours.particles as u64 || t.procs != procs {
        return Err(VersusError::Mismatch {
            found_steps: t.steps,
            found_atoms: t.atoms,
            found_procs: t.procs,
            steps: args.steps,
            atoms: ours.particles,
            procs,
            log: log_path,
        });
    }
    Ok(PeerResult {
        us_per_particle_step: t.seconds * 1e6 / (t.atoms as f64 * t.steps as f64),
        timed: t,
        coordination_number: log.coordination,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_binary_names_the_debian_package() {
        let empty = std::env::temp_dir().join(format!("cosim-versus-empty-{}", std::process::id()));
        std::fs::create_dir_all(&empty).unwrap();
        assert_eq!(find_program(&LIGGGHTS_NAMES, Some(empty.as_os_str())), None);
        assert_eq!(find_program(&LIGGGHTS_NAMES, None), None);
        let text = VersusError::NotInstalled.to_string();
        assert!(
            text.contains("`liggghts`") && text.contains("`lmp_auto`"),
            "{text}"
        );
        assert!(text.contains("apt-get install liggghts"), "{text}");
        std::fs::remove_dir_all(&empty).unwrap();
    }

    #[test]
    fn only_executable_files_are_found() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("cosim-versus-path-{}", std::process::id()));
        let (a, b) = (dir.join("a"), dir.join("b"));
        std::fs::create_dir_all(&a).unwrap();
        std::fs::create_dir_all(b.join("liggghts")).unwrap();
        std::fs::write(a.join("liggghts"), "").unwrap();
        std::fs::write(b.join("lmp_auto"), "").unwrap();
        let path = std::env::join_paths([&a, &b]).unwrap();
        // Not executable, and a folder of that name: neither counts.
        assert_eq!(find_program(&LIGGGHTS_NAMES, Some(&path)), None);
        std::fs::set_permissions(b.join("lmp_auto"), std::fs::Permissions::from_mode(0o755))
            .unwrap();
        assert_eq!(
            find_program(&LIGGGHTS_NAMES, Some(&path)),
            Some(b.join("lmp_auto"))
        );
        std::fs::set_permissions(a.join("liggghts"), std::fs::Permissions::from_mode(0o755))
            .unwrap();
        assert_eq!(
            find_program(&LIGGGHTS_NAMES, Some(&path)),
            Some(a.join("liggghts"))
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
