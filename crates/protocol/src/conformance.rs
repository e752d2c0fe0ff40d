//! The conformance checks, as data: what `cosim conformance` runs against a
//! solver process of each role, in the order it reports them. The kit makes
//! exactly these checks, its tests read this list, and `docs/PROTOCOL.md` §6
//! states each one's expectation and tolerance.

use crate::control::Role;

/// One named check of the conformance kit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CheckSpec {
    /// The name printed in the kit's table.
    pub name: &'static str,
    /// When it passes, in a few words (the full statement is in PROTOCOL.md).
    pub passes_when: &'static str,
    /// Made during the scripted session, so a session that cannot go on
    /// fails it as not run (`false`: made by a separate instance or after it).
    pub in_session: bool,
}

const fn check(name: &'static str, passes_when: &'static str, in_session: bool) -> CheckSpec {
    CheckSpec {
        name,
        passes_when,
        in_session,
    }
}

const HANDSHAKE: CheckSpec = check(
    "handshake",
    "Hello is answered by Ready with our version, role and digest",
    true,
);
const CLEAN_SHUTDOWN: CheckSpec = check(
    "clean_shutdown",
    "after Shutdown the process exits 0 within 2 s",
    true,
);
const NO_LEFTOVER_FILES: CheckSpec = check(
    "no_leftover_files",
    "no iceoryx2 file of the kit's runs remains",
    false,
);

/// The checks of a multibody solver.
pub const MULTIBODY: [CheckSpec; 11] = [
    HANDSHAKE,
    check(
        "free_flight",
        "a body under zero wrench follows x0 + v0 t within 1e-9 m",
        true,
    ),
    check(
        "constant_force",
        "a body under a constant force follows the parabola within 1e-6 relative",
        true,
    ),
    check(
        "constant_torque",
        "an isotropic body under a constant torque spins up as tau t / I within 1e-9",
        true,
    ),
    check(
        "torque_free_energy",
        "an asymmetric free body keeps its kinetic energy within 1e-6",
        true,
    ),
    check(
        "torque_free_momentum",
        "an asymmetric free body keeps its angular momentum within 1e-6",
        true,
    ),
    check(
        "step_order",
        "every Done and every pose sample names the step advanced",
        true,
    ),
    CLEAN_SHUTDOWN,
    check(
        "checkpoint_restart",
        "a restored instance continues bitwise, or checkpoints are declared unsupported",
        true,
    ),
    check(
        "version_refusal",
        "a Hello of another version is refused naming both, exit non-zero within 2 s",
        false,
    ),
    NO_LEFTOVER_FILES,
];

/// The checks of a DEM solver.
pub const DEM: [CheckSpec; 7] = [
    HANDSHAKE,
    check(
        "zero_wrench_clear",
        "a body far from every particle gets exactly zero wrench",
        true,
    ),
    check(
        "hertz_force",
        "a sphere pressed onto a particle reports the Hertz force within 2 %",
        true,
    ),
    check(
        "interface_stiffness",
        "its interface Jacobian has K_zz = -2E* sqrt(R* delta) within 5 %, K and C symmetric (or is absent)",
        true,
    ),
    check(
        "step_order",
        "every Done and every wrench sample names the step advanced",
        true,
    ),
    CLEAN_SHUTDOWN,
    NO_LEFTOVER_FILES,
];

/// The checks of a solver of `role`, in report order.
pub fn checks(role: Role) -> &'static [CheckSpec] {
    match role {
        Role::Multibody => &MULTIBODY,
        Role::Dem => &DEM,
    }
}

/// The names of the checks of `role` made during the scripted session.
pub fn session_checks(role: Role) -> Vec<&'static str> {
    checks(role)
        .iter()
        .filter(|c| c.in_session)
        .map(|c| c.name)
        .collect()
}
