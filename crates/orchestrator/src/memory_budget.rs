//! The memory a run's particles will take, estimated before anything is
//! allocated and set against what the machine has available, so a bed too
//! big for the machine is refused up front instead of swapping or being
//! killed part-way through.

use cosim_scene::Scene;

/// A DEM scene's estimated memory need and the machine's available memory.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MemoryBudget {
    /// Particles of the bed (all of them: the bed is prepared whole).
    pub particles: usize,
    /// Estimated bytes the DEM side holds for them
    /// ([`cosim_dem::memory::estimated_bytes`]).
    pub estimated_bytes: u64,
    /// `MemAvailable` of `/proc/meminfo` \[B\]; none where it cannot be read.
    pub available_bytes: Option<u64>,
}

impl MemoryBudget {
    /// The budget of a scene with a bed; none for a multibody-only scene.
    pub fn of(scene: &Scene) -> Option<Self> {
        let particles = scene.dem.as_ref().and(scene.bed.as_ref())?.count;
        Some(Self {
            particles,
            estimated_bytes: cosim_dem::memory::estimated_bytes(particles),
            available_bytes: mem_available(),
        })
    }

    /// One line for the user: the estimate and what is available.
    pub fn describe(&self) -> String {
        let available = match self.available_bytes {
            Some(b) => format!("{} available", size_text(b)),
            None => "available memory unknown (no /proc/meminfo)".to_string(),
        };
        format!(
            "memory: an estimated {} for {} particles (estimate: {} B per particle), {available}",
            size_text(self.estimated_bytes),
            self.particles,
            cosim_dem::memory::ESTIMATED_BYTES_PER_PARTICLE,
        )
    }

    /// Refuses an estimate beyond the available memory, naming `bed.count`.
    pub fn check(&self) -> Result<(), String> {
        match self.available_bytes {
            Some(available) if self.estimated_bytes > available => Err(format!(
                "bed.count: {} particles need an estimated {} ({} B per particle), more than the \
                 {} this machine has available (MemAvailable in /proc/meminfo)",
                self.particles,
                size_text(self.estimated_bytes),
                cosim_dem::memory::ESTIMATED_BYTES_PER_PARTICLE,
                size_text(available)
            )),
            _ => Ok(()),
        }
    }
}

/// `bytes` in MiB below a GiB, else in GiB.
fn size_text(bytes: u64) -> String {
    let b = bytes as f64;
    if b < (1u64 << 30) as f64 {
        format!("{:.1} MiB", b / (1u64 << 20) as f64)
    } else {
        format!("{:.2} GiB", b / (1u64 << 30) as f64)
    }
}

/// `MemAvailable` of `/proc/meminfo` \[B\].
fn mem_available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    parse_mem_available(&text)
}

/// The `MemAvailable:  N kB` line of a `/proc/meminfo` text, in bytes.
fn parse_mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut words = line.split_whitespace().skip(1);
    let kib: u64 = words.next()?.parse().ok()?;
    (words.next() == Some("kB")).then_some(kib.saturating_mul(1024))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mem_available_is_read_in_bytes() {
        let text = "MemTotal:       24000000 kB\nMemFree:  1 kB\nMemAvailable:   2000 kB\n";
        assert_eq!(parse_mem_available(text), Some(2_048_000));
        assert_eq!(parse_mem_available("MemTotal: 1 kB\n"), None);
    }

    #[test]
    fn an_estimate_beyond_the_available_memory_is_refused_naming_the_count() {
        let budget = |available| MemoryBudget {
            particles: 1000,
            estimated_bytes: 5_000_000,
            available_bytes: available,
        };
        let err = budget(Some(4_000_000)).check().unwrap_err();
        assert!(err.starts_with("bed.count: 1000 particles"), "{err}");
        assert!(budget(Some(6_000_000)).check().is_ok());
        assert!(budget(None).check().is_ok());
    }
}
