//! Transparent huge pages for the large arrays of a run (Linux, glibc).
//!
//! The DEM state of 1e5 particles is about 80 MB in some twenty arrays that
//! every step streams through. On 4 KiB pages that is 20 000 pages, ten
//! times what the second-level TLB maps, and the hardware prefetchers stop
//! at every page boundary. glibc's `glibc.malloc.hugetlb=1` tunable makes
//! malloc advise its large blocks and its heap onto transparent huge pages
//! (where the kernel's mode, `/sys/kernel/mm/transparent_hugepage/enabled`,
//! is `madvise` or `always`; elsewhere the advice does nothing). glibc reads
//! its tunables only when a process starts, so `cosim` executes itself
//! again, once, with the tunable added to `GLIBC_TUNABLES`; the servers it
//! spawns inherit it. Results do not change. `COSIM_HUGE_PAGES=0` leaves the
//! environment as it is (figures with and without: BENCHMARKS.md).

/// The tunable added to `GLIBC_TUNABLES`.
pub const TUNABLE: &str = "glibc.malloc.hugetlb=1";

/// Replaces this process by itself with [`TUNABLE`] set, unless it is set
/// already (or another `glibc.malloc.hugetlb` value is), `COSIM_HUGE_PAGES`
/// is `0`, or this is not Linux with glibc. Returns where it does not
/// replace the process, also when the exec fails.
pub fn reexec_with_huge_pages() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        use std::os::unix::process::CommandExt;
        if std::env::var_os("COSIM_HUGE_PAGES").is_some_and(|v| v == "0") {
            return;
        }
        let current = std::env::var("GLIBC_TUNABLES").unwrap_or_default();
        if current.contains("glibc.malloc.hugetlb") {
            return;
        }
        let mut args = std::env::args_os();
        let arg0 = args
            .next()
            .unwrap_or_else(|| crate::children::self_name().into());
        let value = if current.is_empty() {
            TUNABLE.to_string()
        } else {
            format!("{current}:{TUNABLE}")
        };
        // The path the kernel reports for this image, not `/proc/self/exe`
        // itself: under an exec wrapper (valgrind, an emulator) the latter
        // is the wrapper, which would then be run with cosim's arguments.
        let me = std::env::current_exe().unwrap_or_else(|_| crate::children::SELF_EXE.into());
        // exec returns only when it fails; the run then goes on as it is.
        let _ = std::process::Command::new(me)
            .arg0(arg0)
            .args(args)
            .env("GLIBC_TUNABLES", value)
            .exec();
    }
}
