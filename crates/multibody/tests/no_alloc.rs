//! The stepping loop must not allocate: counted with a global allocator.

mod common;
use common::*;
use cosim_multibody::*;
use nalgebra::{Matrix3, Vector3};
use std::alloc::{GlobalAlloc, Layout, System as Sys};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every method forwards to the system allocator with the caller's
// arguments unchanged, so `Counting` upholds exactly the `GlobalAlloc`
// contract that `System` does; it only counts calls on the side.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: the caller's `alloc` contract (non-zero size layout) is passed on as is.
        unsafe { Sys.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: `p` was allocated by `Sys` with layout `l` (every allocation here goes through `Sys`).
        unsafe { Sys.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: `p` was allocated by `Sys` with layout `l`; the caller guarantees `n` is valid for it.
        unsafe { Sys.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Counting = Counting;

#[test]
fn advance_does_not_allocate_for_any_integrator() {
    let mut b = SystemBuilder::new(Vector3::new(0.0, 0.0, -9.81));
    let lander = b.add_body(body(
        "lander",
        10.0,
        Matrix3::identity(),
        Vector3::new(0.0, 0.0, 1.0),
    ));
    let mut leg_def = body(
        "leg",
        1.0,
        Matrix3::identity() * 0.01,
        Vector3::new(0.0, 0.0, 0.5),
    );
    leg_def.velocity = Vector3::new(0.0, 0.0, -1.0);
    let leg = b.add_body(leg_def);
    b.add_joint(JointDef::world(
        "slide",
        JointKind::Prismatic,
        Some(lander),
        Some(leg),
        Vector3::new(0.0, 0.0, 0.5),
        Vector3::z(),
    ));
    b.add_force(ForceElement::TranslationalSpringDamper {
        name: "strut".into(),
        body_i: Some(lander),
        point_i: Vector3::new(0.0, 0.0, 1.0),
        body_j: Some(leg),
        point_j: Vector3::new(0.0, 0.0, 0.5),
        stiffness: 1e4,
        damping: 50.0,
        free_length: 0.5,
        actuator: TimeFunction::Constant(10.0),
    });
    let mut s = b.build().unwrap();
    s.set_external_wrench(
        leg,
        Vector3::new(1.0, 0.0, 5.0),
        Vector3::new(0.0, 0.1, 0.0),
    )
    .unwrap();
    for integ in [
        Integrator::VelocityVerlet,
        Integrator::Rk4,
        Integrator::generalized_alpha(0.8),
    ] {
        s.advance(1e-3, 2, integ).unwrap();
        let before = ALLOCS.load(Ordering::SeqCst);
        let rep = s.advance(1e-3, 10, integ).unwrap();
        let after = ALLOCS.load(Ordering::SeqCst);
        assert_eq!(after - before, 0, "{integ:?} allocated");
        assert!(rep.constraint_violation < 1e-9);
    }
}
