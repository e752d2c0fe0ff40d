//! End-to-end: the real `cosim` binary spawning the real servers.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use cosim_protocol::cleanup::remaining_files;
use cosim_protocol::RunNames;

mod common;
use common::{alive, cosim, no_run_files, out_dir, repo, spawned_pid, summary, COSIM};

fn small_scene() -> PathBuf {
    repo().join("configs/sphere_drop_small.toml")
}

/// Starts the small scene for [`KILL_DURATION`] into `dir`, output piped.
fn start_long_small_run(dir: &Path) -> Child {
    cosim(&[
        "run",
        small_scene().to_str().unwrap(),
        "--set",
        KILL_DURATION,
        "-o",
        dir.to_str().unwrap(),
    ])
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap()
}

fn rows(dir: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(dir.join("bodies.csv")).unwrap();
    assert!(text.ends_with('\n'), "CSV ends mid-line");
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect()
}

#[test]
fn sphere_drop_small_runs_end_to_end() {
    let dir = run_ok(small_scene().to_str().unwrap(), "ok");
    let s = summary(&dir);
    assert_eq!(s["status"], "completed");
    assert_eq!(s["steps_completed"], 1500);
    assert_eq!(s["particles"], 600);
    // Free fall before contact: z = z0 + v0 t − g t²/2 exactly for RK4 under
    // zero contact wrench (serial scheme, wrench of step k−1).
    let r = rows(&dir);
    for row in r.iter().take(50) {
        let t = row[1];
        let z = 0.13 - 2.0 * t - 0.5 * 9.81 * t * t;
        assert!((row[4] - z).abs() < 1e-9, "t = {t}: z = {} vs {z}", row[4]);
        assert_eq!(row[17], 0.0, "contact force before contact");
    }
    // Momentum crosses the interface: the recorded velocity change over the
    // pulse equals ∫(F/m − g) dt of the recorded interval-mean forces.
    let dv = s["velocity_change_m_s"].as_f64().unwrap();
    let dv_f = s["velocity_change_from_force_m_s"].as_f64().unwrap();
    assert!((dv - dv_f).abs() < 0.02 * dv.abs(), "{dv} vs {dv_f}");
    // The sphere hits at about √(2² + 2 g 0.01) m/s and must stop: Δv > v_impact.
    assert!(dv > 2.0, "{dv}");
    assert!(s["peak_deceleration_g"].as_f64().unwrap() > 1.0);
    for f in [
        "bodies.csv",
        "diagnostics.csv",
        "run.log",
        "dem.log",
        "multibody.log",
        "scene.resolved.json",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    no_run_files(&dir);
}

/// Runs a scene into a fresh output folder and insists it completes.
fn run_ok(scene: impl AsRef<std::ffi::OsStr>, tag: &str) -> PathBuf {
    let dir = out_dir(tag);
    let out = Command::new(COSIM)
        .arg("run")
        .arg(scene)
        .arg("-o")
        .arg(&dir)
        .current_dir(repo())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    dir
}

fn start_and_wait_for_rows(dir: &Path, min_rows: usize) -> (Child, u32, u32) {
    start_with_env_and_wait_for_rows(dir, min_rows, &[])
}

/// [`start_and_wait_for_rows`] with variables added to the environment.
fn start_with_env_and_wait_for_rows(
    dir: &Path,
    min_rows: usize,
    env: &[(&str, &str)],
) -> (Child, u32, u32) {
    let child = cosim(&[
        "run",
        small_scene().to_str().unwrap(),
        "-o",
        dir.to_str().unwrap(),
    ])
    .envs(env.iter().copied())
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let until = Instant::now() + Duration::from_secs(120);
    loop {
        let n = std::fs::read_to_string(dir.join("bodies.csv"))
            .map(|t| t.lines().count())
            .unwrap_or(0);
        if n > min_rows {
            break;
        }
        assert!(Instant::now() < until, "run did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    (
        child,
        spawned_pid(dir, "dem").unwrap(),
        spawned_pid(dir, "multibody").unwrap(),
    )
}

fn wait_output(mut child: Child, within: Duration) -> (Output, Duration) {
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return (child.wait_with_output().unwrap(), start.elapsed());
        }
        if start.elapsed() > within {
            let _ = child.kill();
            panic!("orchestrator did not exit within {within:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

/// SplitMix64: a tiny deterministic generator, so every kill trial is
/// reproducible from the seed it prints.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `lo..=hi`.
    fn between(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.next() % (hi - lo + 1)
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Victim {
    Dem,
    Multibody,
    Orchestrator,
}

impl Victim {
    fn name(self) -> &'static str {
        match self {
            Victim::Dem => "dem",
            Victim::Multibody => "multibody",
            Victim::Orchestrator => "orchestrator",
        }
    }
}

/// Trials per victim, and the bound on how long the survivors may take.
const KILL_TRIALS: u64 = 10;
const SURVIVORS_EXIT_WITHIN: Duration = Duration::from_secs(2);
/// The small scene run for 0.3 s of simulated time (3000 steps of 1e-4 s),
/// killed after 1 to 1200 recorded steps, so a kill never meets the end.
const KILL_DURATION: &str = "duration=0.3";
const KILL_STEPS: u64 = 3000;
const KILL_AFTER_ROWS: (u64, u64) = (1, 1200);
/// The kill follows the sighting of those rows after up to this long [ms], so
/// it does not always fall just after a write of the CSV.
const KILL_DELAY_MAX_MS: u64 = 250;

fn csv_rows_now(dir: &Path) -> u64 {
    std::fs::read_to_string(dir.join("bodies.csv"))
        .map(|t| t.lines().count().saturating_sub(1) as u64)
        .unwrap_or(0)
}

fn run_id_of(dir: &Path) -> Option<String> {
    let log = std::fs::read_to_string(dir.join("run.log")).ok()?;
    Some(
        log.split("run_id=")
            .nth(1)?
            .split_whitespace()
            .next()?
            .to_string(),
    )
}

/// The number in "the orchestrator (pid P) is gone after N completed steps"
/// of a server's log.
fn orphan_steps(dir: &Path, role: &str, orchestrator: u32) -> u64 {
    let log = std::fs::read_to_string(dir.join(format!("{role}.log"))).unwrap();
    let head = format!("the orchestrator (pid {orchestrator}) is gone after ");
    let rest = log
        .split(&head)
        .nth(1)
        .unwrap_or_else(|| panic!("{role}.log does not name the lost orchestrator:\n{log}"));
    rest.split_whitespace().next().unwrap().parse().unwrap()
}

/// What one trial measured.
struct Trial {
    kill_step: u64,
    exit_latency: Duration,
}

/// Runs the small scene, kills `victim` with SIGKILL once bodies.csv holds a
/// seeded random number of rows, and checks everything that must hold after.
fn kill_trial(victim: Victim, seed: u64) -> Trial {
    let mut rng = SplitMix64(seed);
    let after_rows = rng.between(KILL_AFTER_ROWS.0, KILL_AFTER_ROWS.1);
    let delay = Duration::from_millis(rng.between(0, KILL_DELAY_MAX_MS));
    let ctx = format!(
        "victim {} seed {seed:#x} (kill after {after_rows} rows + {} ms)",
        victim.name(),
        delay.as_millis()
    );
    let dir = out_dir(&format!("kill-{}-{seed:x}", victim.name()));
    let mut child = start_long_small_run(&dir);
    let orchestrator = child.id();
    let until = Instant::now() + Duration::from_secs(120);
    while csv_rows_now(&dir) < after_rows {
        assert!(
            child.try_wait().unwrap().is_none(),
            "{ctx}: the run ended early"
        );
        assert!(Instant::now() < until, "{ctx}: run did not start");
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(delay);
    let (dem, mb) = (
        spawned_pid(&dir, "dem").unwrap(),
        spawned_pid(&dir, "multibody").unwrap(),
    );
    let names = RunNames::from_run_id(&run_id_of(&dir).unwrap()).unwrap();
    // Everything of the run iceoryx2 holds right now, node directories
    // included: all of it must be gone in the end.
    let live_files = remaining_files(&names);
    assert!(!live_files.is_empty(), "{ctx}: no iceoryx2 files seen");

    let target = match victim {
        Victim::Dem => dem,
        Victim::Multibody => mb,
        Victim::Orchestrator => orchestrator,
    };
    let killed_at = Instant::now();
    assert_eq!(unsafe { libc_kill(target as i32, 9) }, 0, "{ctx}: kill");
    let survivors: Vec<u32> = [orchestrator, dem, mb]
        .into_iter()
        .filter(|&p| p != target)
        .collect();
    let mut orchestrator_ended = false;
    let exit_latency = loop {
        orchestrator_ended = orchestrator_ended || child.try_wait().unwrap().is_some();
        if orchestrator_ended && survivors.iter().all(|&p| !alive(p)) {
            break killed_at.elapsed();
        }
        if killed_at.elapsed() > Duration::from_secs(10) {
            for p in [orchestrator, dem, mb] {
                unsafe { libc_kill(p as i32, 9) };
            }
            panic!("{ctx}: survivors still running 10 s after the kill");
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    let out = child.wait_with_output().unwrap();
    assert!(
        exit_latency < SURVIVORS_EXIT_WITHIN,
        "{ctx}: the survivors took {exit_latency:?}"
    );
    assert!(
        [orchestrator, dem, mb].iter().all(|&p| !alive(p)),
        "{ctx}: a process of the run is left"
    );

    // Every recorded row is a whole line of numbers, steps 0, 1, 2, … in order.
    let r = rows(&dir);
    for (i, row) in r.iter().enumerate() {
        assert_eq!(row[0], i as f64, "{ctx}: row {i} holds step {}", row[0]);
        assert!(
            row.iter().all(|x| x.is_finite()),
            "{ctx}: row {i} not finite"
        );
    }
    let recorded = r.len() as u64;
    assert!(
        recorded >= after_rows,
        "{ctx}: {recorded} rows, {after_rows} seen before the kill"
    );
    let kill_step = if victim == Victim::Orchestrator {
        assert!(!out.status.success(), "{ctx}");
        // Each server names the orchestrator it lost and how far it got. The
        // orchestrator asks a server for step n only after recording step
        // n − 1, and records step n only after both answered it: so after a
        // server's n-th answer the CSV holds n − 1 or n rows.
        for role in ["dem", "multibody"] {
            let n = orphan_steps(&dir, role, orchestrator);
            assert!(
                recorded + 1 >= n && recorded <= n,
                "{ctx}: {recorded} rows, {role} had answered {n} steps"
            );
        }
        // The killed orchestrator's node is usually left behind, for the next
        // run on this machine to remove; a server that exits after noticing
        // the loss may already have removed it as a dead node. Either way
        // nothing of the run may remain after the following run (checked
        // below).
        let stale = remaining_files(&names).len();
        eprintln!("{ctx}: {stale} iceoryx2 files left for the following run");
        let next = out_dir("after-kill");
        let status = cosim(&[
            "run",
            small_scene().to_str().unwrap(),
            "--set",
            "duration=0.001",
            "-o",
            next.to_str().unwrap(),
        ])
        .output()
        .unwrap()
        .status;
        assert!(status.success(), "{ctx}: the following run failed");
        recorded
    } else {
        let err = String::from_utf8_lossy(&out.stderr);
        let s = summary(&dir);
        assert_eq!(s["status"], "failed", "{ctx}");
        let completed = s["steps_completed"].as_u64().unwrap();
        assert!(
            err.contains(&format!("the {} server", victim.name()))
                && err.contains(&format!("(pid {target})"))
                && err.contains("killed by signal 9 (SIGKILL)")
                && err.contains(&format!("at step {completed}")),
            "{ctx}: {err}"
        );
        assert!(completed < KILL_STEPS, "{ctx}");
        assert_eq!(
            recorded, completed,
            "{ctx}: every completed step is in the CSV"
        );
        completed
    };
    let left: Vec<&PathBuf> = live_files.iter().filter(|p| p.exists()).collect();
    assert!(left.is_empty(), "{ctx}: iceoryx2 files remain: {left:?}");
    assert_eq!(
        remaining_files(&names),
        Vec::<PathBuf>::new(),
        "{ctx}: iceoryx2 files remain"
    );
    eprintln!(
        "kill trial: victim={} seed={seed:#x} rows_before_kill={after_rows} delay_ms={} \
         kill_step={kill_step} survivors_exit_ms={:.1} iceoryx2_entries={}",
        victim.name(),
        delay.as_millis(),
        exit_latency.as_secs_f64() * 1e3,
        live_files.len()
    );
    Trial {
        kill_step,
        exit_latency,
    }
}

/// `KILL_TRIALS` seeded trials of one victim; `COSIM_KILL_SEED=<seed>` reruns
/// one printed seed.
fn kill_trials(victim: Victim) {
    let base = 0xc05e_0000 + ((victim as u64) << 8);
    let seeds: Vec<u64> = match std::env::var("COSIM_KILL_SEED") {
        Ok(v) => vec![u64::from_str_radix(v.trim_start_matches("0x"), 16).unwrap()],
        Err(_) => (0..KILL_TRIALS).map(|i| base + i).collect(),
    };
    let trials: Vec<Trial> = seeds.iter().map(|&s| kill_trial(victim, s)).collect();
    let worst = trials.iter().map(|t| t.exit_latency).max().unwrap();
    let steps: Vec<u64> = trials.iter().map(|t| t.kill_step).collect();
    eprintln!(
        "kill trials: victim={} trials={} seeds={:#x}..={:#x} kill_steps={steps:?} \
         worst_survivors_exit_ms={:.1}",
        victim.name(),
        trials.len(),
        seeds[0],
        seeds[seeds.len() - 1],
        worst.as_secs_f64() * 1e3
    );
}

#[test]
fn killing_the_dem_server_at_random_steps_stops_the_run_naming_it() {
    kill_trials(Victim::Dem);
}

#[test]
fn killing_the_multibody_server_at_random_steps_stops_the_run_naming_it() {
    kill_trials(Victim::Multibody);
}

#[test]
fn a_killed_orchestrators_servers_exit_on_their_own_at_random_steps() {
    kill_trials(Victim::Orchestrator);
}

#[test]
fn ctrl_c_stops_the_run_cleanly() {
    let dir = out_dir("sigint");
    let (child, dem, mb) = start_and_wait_for_rows(&dir, 50);
    unsafe { libc_kill(child.id() as i32, 2) };
    let (out, took) = wait_output(child, Duration::from_secs(10));
    assert!(took < Duration::from_secs(3), "took {took:?}");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("interrupted"));
    assert!(!alive(dem) && !alive(mb));
    no_run_files(&dir);
}

/// `cosim` executes itself again with glibc's huge-page tunable (see
/// `huge_pages.rs`), its servers inherit it, and `COSIM_HUGE_PAGES=0`
/// leaves the environment alone.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[test]
fn a_run_and_its_servers_start_with_glibcs_huge_page_tunable() {
    let environ = |pid: u32| std::fs::read(format!("/proc/{pid}/environ")).unwrap();
    let has_tunable = |env: &[u8]| {
        env.split(|&b| b == 0).any(|var| {
            var.starts_with(b"GLIBC_TUNABLES=")
                && String::from_utf8_lossy(var).contains("glibc.malloc.hugetlb=1")
        })
    };
    let dir = out_dir("thp-on");
    let (child, dem, mb) = start_and_wait_for_rows(&dir, 5);
    let (orchestrator, server) = (environ(child.id()), environ(dem));
    unsafe { libc_kill(child.id() as i32, 2) };
    let _ = wait_output(child, Duration::from_secs(10));
    assert!(!alive(dem) && !alive(mb));
    assert!(
        has_tunable(&orchestrator),
        "orchestrator environment lacks it"
    );
    assert!(has_tunable(&server), "DEM server environment lacks it");

    let dir = out_dir("thp-off");
    let (child, dem, mb) = start_with_env_and_wait_for_rows(&dir, 5, &[("COSIM_HUGE_PAGES", "0")]);
    let (orchestrator, server) = (environ(child.id()), environ(dem));
    unsafe { libc_kill(child.id() as i32, 2) };
    let _ = wait_output(child, Duration::from_secs(10));
    assert!(!alive(dem) && !alive(mb));
    assert!(!has_tunable(&orchestrator) && !has_tunable(&server));
}

#[test]
fn two_runs_of_the_same_scene_at_once_give_identical_results() {
    let dirs = [out_dir("twin-a"), out_dir("twin-b")];
    let children: Vec<Child> = dirs
        .iter()
        .map(|d| {
            cosim(&[
                "run",
                small_scene().to_str().unwrap(),
                "-o",
                d.to_str().unwrap(),
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
        })
        .collect();
    for c in children {
        let (out, _) = wait_output(c, Duration::from_secs(120));
        assert!(out.status.success());
    }
    let a = std::fs::read(dirs[0].join("bodies.csv")).unwrap();
    let b = std::fs::read(dirs[1].join("bodies.csv")).unwrap();
    assert!(a.len() > 1000);
    assert!(a == b, "concurrent runs of one scene differ");
    for d in &dirs {
        no_run_files(d);
    }
}

fn write_scene(tag: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(small_scene()).unwrap();
    let p = out_dir(tag).with_extension("toml");
    std::fs::write(&p, edit(text)).unwrap();
    p
}

/// A refused-scene case: its name, the edit of the scene text, the key
/// path the error must name.
type Mutation = (&'static str, fn(String) -> String, &'static str);

#[test]
fn a_bad_scene_is_refused_by_key_path_before_anything_runs() {
    let cases: [Mutation; 5] = [
        (
            "mass",
            |t| t.replace("mass = 0.5105", "mass = -1"),
            "bodies[0].mass: must be > 0, got -1",
        ),
        (
            "typo",
            |t| t.replace("restitution = 0.66", "restitusion = 0.66"),
            "interactions[0]",
        ),
        (
            "radius",
            |t| t.replace("radius = 0.005 }", "radius = -0.005 }"),
            "particles.size.radius: must be > 0",
        ),
        ("dt", |t| t.replace("dt = 2e-5", "dt = 1e-3"), "dem.dt"),
        (
            "ratio",
            |t| t.replace("interval = 1e-4", "interval = 1.5e-4"),
            "coupling.interval: must be a whole multiple of dem.dt",
        ),
    ];
    for (tag, edit, expected) in cases {
        let scene = write_scene(tag, edit);
        let out = cosim(&["validate", scene.to_str().unwrap()])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{tag}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expected), "{tag}: {err}");
        let dir = out_dir(&format!("bad-{tag}"));
        let out = cosim(&["run", scene.to_str().unwrap(), "-o", dir.to_str().unwrap()])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{tag}");
        assert!(!dir.exists(), "{tag}: a refused scene wrote output");
    }
}

/// Complete elliptic integral of the first kind K(k) by the arithmetic–geometric mean.
fn elliptic_k(k: f64) -> f64 {
    let (mut a, mut b) = (1.0f64, (1.0 - k * k).sqrt());
    while (a - b).abs() > 1e-15 {
        (a, b) = (0.5 * (a + b), (a * b).sqrt());
    }
    std::f64::consts::PI / (2.0 * a)
}

#[test]
fn a_multibody_only_pendulum_swings_with_the_exact_period() {
    let dir = run_ok(
        repo().join("configs/pendulum.toml").to_str().unwrap(),
        "pendulum",
    );
    assert!(
        !dir.join("dem.log").exists(),
        "no DEM process for a multibody-only scene"
    );
    // x of the bob crosses zero at the bottom of each swing: every half period.
    let r = rows(&dir);
    let mut crossings = Vec::new();
    for w in r.windows(2) {
        let (t0, x0, t1, x1) = (w[0][1], w[0][2], w[1][1], w[1][2]);
        if x0 > 0.0 && x1 <= 0.0 || x0 < 0.0 && x1 >= 0.0 {
            crossings.push(t0 + (t1 - t0) * x0 / (x0 - x1));
        }
    }
    assert!(crossings.len() >= 3, "{crossings:?}");
    let period = 2.0 * (crossings[2] - crossings[1]);
    let (m, l, g, i_cm) = (1.0f64, 1.0f64, 9.81f64, 1e-4f64);
    let exact = 4.0
        * ((m * l * l + i_cm) / (m * g * l)).sqrt()
        * elliptic_k((std::f64::consts::FRAC_PI_4).sin());
    assert!(
        (period - exact).abs() / exact < 1e-4,
        "period {period} s vs exact {exact} s"
    );
}

#[test]
fn a_prescribed_body_runs_without_a_multibody_process() {
    let scene = write_scene("prescribed", |t| {
        t.replace(
            "name = \"sphere_drop_small\"",
            "name = \"sphere_push_small\"",
        )
        .replace(
            "velocity = [0.0, 0.0, -2.0]",
            "velocity = [0.0, 0.0, -0.5]\nmotion = { kind = \"prescribed\" }",
        )
        .replace("duration = 0.15", "duration = 0.1")
    });
    let dir = out_dir("prescribed");
    let out = cosim(&["run", scene.to_str().unwrap(), "-o", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        !dir.join("multibody.log").exists(),
        "a prescribed scene started a multibody process"
    );
    let r = rows(&dir);
    assert_eq!(r.len(), 1000);
    for row in &r {
        let t = row[1];
        assert!(
            (row[4] - (0.13 - 0.5 * t)).abs() < 1e-12,
            "prescribed z at t = {t}"
        );
    }
    // Pushed 5 cm down at constant speed its bottom ends 2 cm into the bed:
    // the soil pushes back, upwards.
    let peak_up = r.iter().map(|row| row[17]).fold(f64::MIN, f64::max);
    assert!(peak_up > 0.1, "peak upward force {peak_up} N");
    no_run_files(&dir);
}

#[test]
fn a_stopped_server_is_reported_as_hung_after_its_deadline() {
    let scene = write_scene("hang", |t| {
        t.replace(
            "wait = \"block\"",
            "wait = \"block\"\nstep_deadline_s = 1.0",
        )
    });
    let dir = out_dir("hang");
    let child = cosim(&["run", scene.to_str().unwrap(), "-o", dir.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let until = Instant::now() + Duration::from_secs(120);
    while std::fs::read_to_string(dir.join("bodies.csv"))
        .map(|t| t.lines().count())
        .unwrap_or(0)
        < 50
    {
        assert!(Instant::now() < until, "run did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    let dem = spawned_pid(&dir, "dem").unwrap();
    let mb = spawned_pid(&dir, "multibody").unwrap();
    unsafe { libc_kill(dem as i32, 19) };
    let (out, took) = wait_output(child, Duration::from_secs(10));
    assert!(took < Duration::from_secs(4), "took {took:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("the dem server")
            && err.contains("did not answer within 1 s")
            && err.contains("at step"),
        "{err}"
    );
    assert!(!alive(dem) && !alive(mb));
    no_run_files(&dir);
}

fn csv_columns(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    (
        header,
        lines
            .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
            .collect(),
    )
}

#[test]
fn the_lander_struts_carry_its_momentum_change() {
    let dir = run_ok(
        repo().join("configs/lander_legs.toml").to_str().unwrap(),
        "lander",
    );
    let (vh, values) = csv_columns(&dir.join("multibody_values.csv"));
    let struts: Vec<usize> = vh
        .iter()
        .enumerate()
        .filter(|(_, h)| h.starts_with("spring:strut"))
        .map(|(i, _)| i)
        .collect();
    assert_eq!(struts.len(), 4);
    let (bh, bodies) = csv_columns(&dir.join("bodies.csv"));
    let vz = bh.iter().position(|h| h == "lander_vz").unwrap();
    // The lander body feels only gravity and its four struts (the prismatic
    // joints are along z and carry no axial load, the limits are not reached):
    // ∫(ΣF_strut − m g) dt = m (v_end − v_0).
    let (m, g, dt, v0) = (12.0, 9.81, 2e-4, -1.0);
    let f: Vec<f64> = values
        .iter()
        .map(|r| struts.iter().map(|&i| r[i]).sum())
        .collect();
    let impulse: f64 =
        f.windows(2).map(|w| 0.5 * (w[0] + w[1]) * dt).sum::<f64>() + 0.5 * f[0] * dt;
    let duration = bodies.last().unwrap()[1];
    let lhs = impulse - m * g * duration;
    let rhs = m * (bodies.last().unwrap()[vz] - v0);
    assert!(
        (lhs - rhs).abs() < 0.01 * rhs.abs(),
        "strut impulse {lhs} N·s vs momentum change {rhs} N·s"
    );
    let peak = f.iter().cloned().fold(0.0, f64::max);
    assert!(
        peak > 2.0 * m * g,
        "touchdown peak {peak} N should exceed twice the weight"
    );
    let (dh, diag) = csv_columns(&dir.join("diagnostics.csv"));
    let cv = dh
        .iter()
        .position(|h| h == "multibody_constraint_violation")
        .unwrap();
    let worst = diag.iter().map(|r| r[cv]).fold(0.0, f64::max);
    assert!(worst < 1e-8, "constraint violation {worst}");
}

const FORCE_ELEMENTS_SCENE: &str = r#"
name = "force_elements"
duration = 2.0
gravity = [0.0, 0.0, 0.0]

[coupling]
interval = 1e-3

[multibody]
integrator = "rk4"
substeps = 2

[[bodies]]
name = "rotor"
mass = 1.0
inertia = [0.5, 0.5, 0.5]
position = [0.0, 0.0, 0.0]
angular_velocity = [0.0, 0.0, 0.1]

[[bodies]]
name = "driven"
mass = 1.0
inertia = [0.5, 0.5, 0.5]
position = [2.0, 0.0, 0.0]

[[bodies]]
name = "mount"
mass = 1.0
inertia = [0.5, 0.5, 0.5]
position = [4.0, 0.0, 0.0]
velocity = [0.0, 0.0, 0.1]

[[multibody.joints]]
kind = "revolute"
body_a = "ground"
body_b = "rotor"
point = [0.0, 0.0, 0.0]
axis = [0.0, 0.0, 1.0]

[[multibody.joints]]
kind = "revolute"
body_a = "ground"
body_b = "driven"
point = [2.0, 0.0, 0.0]
axis = [0.0, 0.0, 1.0]

[[multibody.rotational_springs]]
name = "torsion"
body_a = "ground"
body_b = "rotor"
axis = [0.0, 0.0, 1.0]
stiffness = 2.0

[[multibody.bushings]]
name = "mount"
body_a = "ground"
body_b = "mount"
point = [4.0, 0.0, 0.0]
stiffness = [100.0, 100.0, 100.0]
rotational_stiffness = [10.0, 10.0, 10.0]

[[multibody.drivers]]
name = "crank"
joint = 1
coordinate = "angle"
amplitude = 0.3
omega = 3.0
"#;

#[test]
fn torsion_spring_bushing_and_driver_follow_their_closed_forms() {
    let scene = std::env::temp_dir().join(format!(
        "cosim-e2e-{}-force-elements.toml",
        std::process::id()
    ));
    std::fs::write(&scene, FORCE_ELEMENTS_SCENE).unwrap();
    let dir = out_dir("force-elements");
    let out = cosim(&["run", scene.to_str().unwrap(), "-o", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (h, rows) = csv_columns(&dir.join("bodies.csv"));
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let (rq_w, rq_z, dq_w, dq_z, mz) = (
        col("rotor_qw"),
        col("rotor_qz"),
        col("driven_qw"),
        col("driven_qz"),
        col("mount_z"),
    );
    for r in &rows {
        let t = r[1];
        // Torsion spring: θ = (ω0/Ω) sin Ω t, Ω = √(K/I) = 2 rad/s.
        let theta = 2.0 * r[rq_z].atan2(r[rq_w]);
        assert!(
            (theta - 0.05 * (2.0 * t).sin()).abs() < 1e-6,
            "rotor at t = {t}: {theta}"
        );
        // Driver: θ = 0.3 sin 3t exactly.
        let driven = 2.0 * r[dq_z].atan2(r[dq_w]);
        assert!(
            (driven - 0.3 * (3.0 * t).sin()).abs() < 1e-6,
            "driven at t = {t}: {driven}"
        );
        // Bushing: z = (v0/Ω) sin Ω t, Ω = √(k/m) = 10 rad/s.
        assert!(
            (r[mz] - 0.01 * (10.0 * t).sin()).abs() < 1e-6,
            "mount at t = {t}: {}",
            r[mz]
        );
    }
}

#[test]
fn the_parallel_scheme_with_spinning_waits_agrees_with_serial() {
    let serial = run_ok(small_scene(), "scheme-serial");
    let scene = write_scene("parallel", |t| {
        t.replace("scheme = \"serial\"", "scheme = \"parallel\"")
            .replace("wait = \"block\"", "wait = \"spin\"")
    });
    let parallel = run_ok(&scene, "scheme-parallel");
    let (a, b) = (summary(&serial), summary(&parallel));
    assert_eq!(b["steps_completed"], 1500);
    // One interval of lag on the DEM side (the pose is extrapolated from step
    // k−1): at 1e-4 s per interval and a ~1 ms contact, the metrics move by a
    // few per cent, not more.
    for key in [
        "peak_deceleration_g",
        "max_penetration_m",
        "velocity_change_m_s",
    ] {
        let (x, y) = (a[key].as_f64().unwrap(), b[key].as_f64().unwrap());
        assert!(
            (x - y).abs() < 0.05 * x.abs(),
            "{key}: serial {x} vs parallel {y}"
        );
    }
    assert_ne!(
        a["peak_deceleration_g"], b["peak_deceleration_g"],
        "the schemes must differ by their lag"
    );
    no_run_files(&parallel);
}

/// Which of `files` a process running as user and group 65534 (nobody) can
/// open for reading or writing, as `sh`'s `-r`/`-w` tests report.
fn openable_by_nobody(files: &[&PathBuf]) -> Vec<String> {
    use std::os::unix::process::CommandExt;
    let mut cmd = Command::new("/bin/sh");
    cmd.args([
        "-c",
        r#"for f; do if [ -r "$f" ] || [ -w "$f" ]; then echo "$f"; fi; done"#,
        "sh",
    ])
    .args(files);
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            if libc::setgroups(0, std::ptr::null()) != 0
                || libc::setgid(65534) != 0
                || libc::setuid(65534) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "{out:?}");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(str::to_string)
        .collect()
}

#[test]
fn a_live_runs_iceoryx2_resources_are_owner_only_and_carry_its_prefix() {
    use std::collections::BTreeMap;
    use std::os::unix::fs::MetadataExt;

    use cosim_protocol::cleanup::node_directories;
    use cosim_protocol::{BodyPose, StepHeader};
    use iceoryx2::node::NodeView;
    use iceoryx2::prelude::*;

    let dir = out_dir("owner-only");
    let child = start_long_small_run(&dir);
    let until = Instant::now() + Duration::from_secs(120);
    while csv_rows_now(&dir) < 50 {
        assert!(Instant::now() < until, "run did not start");
        std::thread::sleep(Duration::from_millis(5));
    }
    let names = RunNames::from_run_id(&run_id_of(&dir).unwrap()).unwrap();
    let prefix = names.prefix();
    let entries = remaining_files(&names);
    let node_dirs = node_directories(&names);

    // The only entries without the run's prefix are the node directories,
    // which iceoryx2 names by node id: one per process of the run, the ids
    // iceoryx2 itself lists for the run's nodes, holding only prefixed files.
    let mut ids = Vec::new();
    let _ = Node::<ipc::Service>::list(&names.config(), |state| {
        if let NodeState::Alive(view) = state {
            ids.push(view.id().value().to_string());
        }
        CallbackProgression::Continue
    });
    ids.sort();
    let mut dir_names: Vec<String> = node_dirs
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    dir_names.sort();
    assert_eq!(ids.len(), 3, "orchestrator, DEM and multibody nodes");
    assert_eq!(dir_names, ids, "node directories are the run's nodes");
    for d in &node_dirs {
        for e in std::fs::read_dir(d).unwrap().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            assert!(name.starts_with(&prefix), "{}/{name}", d.display());
        }
    }

    let uid = unsafe { libc::geteuid() };
    let mut modes: BTreeMap<String, usize> = BTreeMap::new();
    let mut files = Vec::new();
    for p in &entries {
        let meta = std::fs::symlink_metadata(p).unwrap();
        let mode = meta.mode() & 0o7777;
        assert_eq!(mode & 0o077, 0, "{} has mode {mode:04o}", p.display());
        assert_eq!(
            meta.uid(),
            uid,
            "{} belongs to uid {}",
            p.display(),
            meta.uid()
        );
        let named = p
            .file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with(&prefix);
        assert!(named || node_dirs.contains(p), "{}", p.display());
        let kind = if meta.is_dir() { "directory" } else { "file" };
        *modes.entry(format!("{mode:04o} {kind}")).or_default() += 1;
        if !meta.is_dir() {
            files.push(p);
        }
    }
    let in_shm = files.iter().filter(|p| p.starts_with("/dev/shm")).count();
    assert!(in_shm > 0, "no shared memory of the run in /dev/shm");
    assert!(
        files
            .iter()
            .any(|p| p.to_string_lossy().ends_with(".global_mgmt")),
        "the global management segment (0666 from iceoryx2) is among them"
    );

    // A process of another run (another prefix) does not even find the
    // run's services; with the run's own names the same call attaches.
    let other = RunNames::unique();
    let node = NodeBuilder::new()
        .config(&other.config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap();
    let open = |names: &RunNames| {
        node.service_builder(&names.poses())
            .publish_subscribe::<[BodyPose]>()
            .user_header::<StepHeader>()
            .open()
            .map(|_| ())
    };
    assert!(open(&other).is_err(), "another run attached to the poses");
    drop(node);
    let own = NodeBuilder::new()
        .config(&names.config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap();
    let attached = own
        .service_builder(&names.poses())
        .publish_subscribe::<[BodyPose]>()
        .user_header::<StepHeader>()
        .open();
    assert!(attached.is_ok(), "{attached:?}");
    drop(attached);
    drop(own);
    cosim_protocol::cleanup::remove_all(&other);

    // Another user cannot open any of them (checked when this test may
    // switch users, i.e. runs as root).
    let other_user = if uid == 0 {
        let opened = openable_by_nobody(&files);
        assert!(opened.is_empty(), "user nobody can open {opened:?}");
        "user nobody opened 0 files"
    } else {
        "not root: the check as another user was skipped"
    };
    eprintln!(
        "iceoryx2 entries of a live run: {} ({} in /dev/shm), modes {modes:?}; {other_user}",
        entries.len(),
        in_shm
    );

    unsafe { libc_kill(child.id() as i32, 2) };
    let (out, _) = wait_output(child, Duration::from_secs(10));
    assert!(String::from_utf8_lossy(&out.stderr).contains("interrupted"));
    let left: Vec<&PathBuf> = entries.iter().filter(|p| p.exists()).collect();
    assert!(left.is_empty(), "left after the run: {left:?}");
    no_run_files(&dir);
}
