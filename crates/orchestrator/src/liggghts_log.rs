//! Reading what LIGGGHTS wrote to its log for `cosim bench dem --versus
//! liggghts`: the timed run's loop time (LIGGGHTS' own clock around its
//! stepping loop, setup excluded), its neighbour-list builds, and the
//! coordination number the script prints at the end
//! ([`crate::liggghts_input`]).

use crate::liggghts_input::COORDINATION_MARKER;

/// One `run` as its "Loop time of" line reports it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopTime {
    /// Wall time of the stepping loop \[s\].
    pub seconds: f64,
    /// MPI processes.
    pub procs: usize,
    /// Steps.
    pub steps: u64,
    /// Atoms at the end.
    pub atoms: u64,
    /// Neighbour-list builds during the run (the "Neighbor list builds"
    /// line after it).
    pub neighbour_builds: Option<u64>,
}

/// The figures of a `--versus` script's log.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VersusLog {
    /// The timed run (the script's second `run`).
    pub timed: LoopTime,
    /// Particle–particle contacts per particle at the end, each counted at
    /// both particles.
    pub coordination: f64,
}

/// A log without the figures a `--versus` script leaves.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LogError {
    /// Fewer `run`s finished than the script has before its count.
    #[error(
        "the log reports {found} finished runs, not the 3 of the script (did LIGGGHTS stop early?)"
    )]
    Runs {
        /// "Loop time of" lines found.
        found: usize,
    },
    /// A "Loop time of" line that does not read as LIGGGHTS 3 writes it.
    #[error("unreadable loop time line {line:?}")]
    LoopLine {
        /// The line.
        line: String,
    },
    /// The closing coordination line is missing or unreadable.
    #[error("no readable {COORDINATION_MARKER:?} line")]
    Coordination,
}

/// Reads "Loop time of T on P procs for N steps with A atoms[, …]".
fn loop_time(line: &str) -> Option<LoopTime> {
    let w: Vec<&str> = line.split_whitespace().collect();
    if w.len() < 12 || w[4] != "on" || w[6] != "procs" || w[9] != "steps" || w[10] != "with" {
        return None;
    }
    Some(LoopTime {
        seconds: w[3].parse().ok()?,
        procs: w[5].parse().ok()?,
        steps: w[8].parse().ok()?,
        atoms: w[11].trim_end_matches(',').parse().ok()?,
        neighbour_builds: None,
    })
}

/// Parses a log of the `--versus` script.
pub fn parse(log: &str) -> Result<VersusLog, LogError> {
    let mut runs: Vec<LoopTime> = Vec::new();
    let mut coordination = None;
    for line in log.lines() {
        if line.starts_with("Loop time of ") {
            runs.push(loop_time(line).ok_or_else(|| LogError::LoopLine { line: line.into() })?);
        } else if let Some(n) = line.strip_prefix("Neighbor list builds = ") {
            if let Some(run) = runs.last_mut().filter(|r| r.neighbour_builds.is_none()) {
                run.neighbour_builds = n.trim().parse().ok();
            }
        } else if let Some(z) = line.strip_prefix(COORDINATION_MARKER) {
            coordination = Some(z.trim().parse().map_err(|_| LogError::Coordination)?);
        }
    }
    if runs.len() < 3 {
        return Err(LogError::Runs { found: runs.len() });
    }
    Ok(VersusLog {
        timed: runs[1],
        coordination: coordination.ok_or(LogError::Coordination)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shape of a LIGGGHTS 3.8 log of the script (figures made up).
    const LOG: &str = "\
Setting up run at Sun Dec 20 02:38:30 2026
Loop time of 0.00047 on 1 procs for 1 steps with 500 atoms, finish time Sun Dec 20 02:38:30 2026
Neighbor list builds = 0
Dangerous builds = 0
Loop time of 0.0312 on 2 procs for 50 steps with 500 atoms, finish time Sun Dec 20 02:38:31 2026

Pair  time (%) = 0.02 (64)
Total # of neighbors = 1444
Neighbor list builds = 3
Dangerous builds = 0
Loop time of 1.9e-06 on 1 procs for 0 steps with 500 atoms, finish time Sun Dec 20 02:38:31 2026
Neighbor list builds = 0
cosim-versus coordination 4.772
";

    #[test]
    fn the_timed_run_and_the_closing_count_are_read() {
        let log = parse(LOG).unwrap();
        assert_eq!(
            log.timed,
            LoopTime {
                seconds: 0.0312,
                procs: 2,
                steps: 50,
                atoms: 500,
                neighbour_builds: Some(3),
            }
        );
        assert_eq!(log.coordination, 4.772);
    }

    #[test]
    fn a_log_that_stops_early_says_so() {
        let cut = &LOG[..LOG.find("Loop time of 1.9e-06").unwrap()];
        assert_eq!(parse(cut), Err(LogError::Runs { found: 2 }));
        let no_count = LOG.replace("cosim-versus coordination 4.772\n", "");
        assert_eq!(parse(&no_count), Err(LogError::Coordination));
        let bad = LOG.replace("on 2 procs", "on two procs");
        assert!(matches!(parse(&bad), Err(LogError::LoopLine { .. })));
    }
}
