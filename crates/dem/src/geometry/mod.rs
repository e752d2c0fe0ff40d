//! Rigid surfaces a particle can touch: analytic primitives and triangle meshes.
//!
//! Every shape works in its own body frame. The DEM world transforms a particle
//! centre into the body frame, asks the shape for contacts, and transforms the
//! result back.
//!
//! Conventions shared by every shape:
//!
//! * lengths are metres, all vectors are expressed in the body frame;
//! * for a sphere of centre **c** and radius r, a contact reports the closest
//!   surface point **p**, the unit normal **n** = (**c** − **p**)/|**c** − **p**|
//!   (or the outward face normal when the centre lies on or inside the solid),
//!   and the overlap δ = r − d, where d is the signed distance from the surface
//!   to the centre along **n** (d < 0 once the centre has passed into a solid);
//! * a contact is reported when δ > −margin, so a positive margin lets the
//!   caller keep near-contacts in a neighbour list;
//! * `feature` names the face, edge, vertex or wall that produced the contact
//!   and stays the same for as long as the sphere stays in that feature's
//!   region, which is what tangential-history keying needs.
//!
//! Shapes: [`Plane`], [`BoxContainer`], [`SphereShape`], [`HemisphericalShell`],
//! [`Cylinder`] and [`TriMesh`] (loaded from STL through [`read_stl`]).

use nalgebra::Vector3;

mod box_container;
mod cylinder;
mod face_bvh;
mod face_grid;
mod hemisphere;
mod plane;
mod sphere;
mod stl;
pub mod tessellate;
mod trimesh;

pub use box_container::BoxContainer;
pub use cylinder::Cylinder;
pub use hemisphere::HemisphericalShell;
pub use plane::Plane;
pub use sphere::SphereShape;
pub use stl::{read_stl, write_stl, StlError};
pub use trimesh::{
    MeshError, MeshFeature, TriMesh, DEFAULT_CREASE_ANGLE, DEFAULT_RELATIVE_WELD_TOLERANCE,
};

/// One contact between a sphere and a rigid surface, in the body frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceContact {
    /// Closest point on the surface \[m\].
    pub point: Vector3<f64>,
    /// Unit normal from the surface towards the sphere centre.
    pub normal: Vector3<f64>,
    /// Overlap δ = r − distance \[m\]; positive means touching.
    pub overlap: f64,
    /// Stable identifier of the surface feature (face, wall, ...) used to key
    /// tangential contact history; unique within one shape.
    pub feature: u32,
    /// Radius of curvature of the surface at the contact point \[m\]: positive
    /// where the surface is convex (a sphere's radius), negative where it is
    /// concave (the inside of a shell), infinite where it is flat. Edges,
    /// rims and mesh features count as flat (the usual DEM wall convention);
    /// so does a cylinder's side, whose single curvature is neglected. The
    /// Hertz effective radius is R* = 1/(1/r + 1/R_surface).
    pub curvature_radius: f64,
}

impl SurfaceContact {
    /// Hertz effective radius R* = 1/(1/r + 1/R_surface) \[m\] of a particle of
    /// radius `r` against this contact; flat surfaces give r, and a concave
    /// surface tighter than the particle is treated as flat.
    #[inline]
    pub fn effective_radius(&self, r: f64) -> f64 {
        let k = 1.0 / r + 1.0 / self.curvature_radius;
        if k > 0.0 && k <= 2.0 / r {
            1.0 / k
        } else {
            r
        }
    }
}

/// A rigid surface in its body frame.
pub trait Surface: Send + Sync {
    /// Radius \[m\] of a sphere about the body origin that encloses the surface.
    fn bounding_radius(&self) -> f64;
    /// Calls `emit` for every contact of the sphere (centre `c`, radius `r`)
    /// with overlap > −`margin`. Must not allocate.
    fn sphere_contacts(
        &self,
        c: &Vector3<f64>,
        r: f64,
        margin: f64,
        emit: &mut dyn FnMut(SurfaceContact),
    );
    /// Appends display triangles of the surface in the body frame \[m\] (for
    /// ParaView output; containers and planes add none).
    fn display_triangles(&self, _out: &mut Vec<[Vector3<f64>; 3]>) {}
}

/// Unit vector e_ρ = (x, y, 0)/ρ pointing away from the z axis, and ρ.
///
/// On the axis (ρ = 0) any radial direction is as good as another; +x is used
/// so the result is deterministic.
pub(crate) fn radial_frame(c: &Vector3<f64>) -> (Vector3<f64>, f64) {
    let rho = c.x.hypot(c.y);
    if rho > 0.0 {
        (Vector3::new(c.x / rho, c.y / rho, 0.0), rho)
    } else {
        (Vector3::x(), 0.0)
    }
}

#[cfg(test)]
pub(crate) mod test_support {
    use super::{Surface, SurfaceContact};
    use nalgebra::Vector3;

    /// Collects every contact a shape reports for one sphere.
    pub fn contacts(s: &dyn Surface, c: Vector3<f64>, r: f64, margin: f64) -> Vec<SurfaceContact> {
        let mut out = Vec::new();
        s.sphere_contacts(&c, r, margin, &mut |k| out.push(k));
        out
    }

    /// Asserts that two vectors agree component-wise to `tol`.
    pub fn assert_vec(a: Vector3<f64>, b: Vector3<f64>, tol: f64) {
        assert!(
            (a - b).amax() <= tol,
            "vectors differ: {a:?} vs {b:?} (tol {tol})"
        );
    }

    /// Counts heap allocations per thread so tests can check that a query
    /// does not allocate.
    struct CountingAllocator;

    thread_local! {
        static ALLOCATIONS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
    }

    // SAFETY: every call forwards to the system allocator unchanged; the
    // thread-local counter is a const-initialised `Cell` without destructor,
    // so touching it cannot allocate or recurse.
    unsafe impl std::alloc::GlobalAlloc for CountingAllocator {
        unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
            let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
            unsafe { std::alloc::System.alloc(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
            unsafe { std::alloc::System.dealloc(ptr, layout) }
        }
        unsafe fn realloc(
            &self,
            ptr: *mut u8,
            layout: std::alloc::Layout,
            new_size: usize,
        ) -> *mut u8 {
            let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
            unsafe { std::alloc::System.realloc(ptr, layout, new_size) }
        }
    }

    #[global_allocator]
    static ALLOCATOR: CountingAllocator = CountingAllocator;

    /// Number of heap allocations `f` makes on the calling thread.
    pub fn allocations_during(f: impl FnOnce()) -> usize {
        let before = ALLOCATIONS.with(|a| a.get());
        f();
        ALLOCATIONS.with(|a| a.get()) - before
    }

    /// Asserts that two scalars agree to `tol`.
    pub fn assert_close(a: f64, b: f64, tol: f64) {
        assert!((a - b).abs() <= tol, "{a} vs {b} (tol {tol})");
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::allocations_during;
    use super::*;

    #[test]
    fn queries_do_not_allocate() {
        let mesh = TriMesh::new(
            vec![
                Vector3::new(-1.0, -1.0, 0.0),
                Vector3::new(1.0, -1.0, 0.0),
                Vector3::new(1.0, 1.0, 0.0),
                Vector3::new(-1.0, 1.0, 0.0),
            ],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .unwrap();
        let shapes: Vec<Box<dyn Surface>> = vec![
            Box::new(Plane::new(Vector3::zeros(), Vector3::z())),
            Box::new(BoxContainer::open_top(
                Vector3::repeat(-1.0),
                Vector3::repeat(1.0),
            )),
            Box::new(SphereShape::new(0.5)),
            Box::new(HemisphericalShell::with_thickness(0.5, 0.02)),
            Box::new(Cylinder::new(0.3, 0.4)),
            Box::new(mesh),
        ];
        let centres = [
            Vector3::new(0.0, 0.0, 0.05),
            Vector3::new(0.3, 0.3, 0.05),
            Vector3::new(1.0, 1.0, 1.02),
            Vector3::new(0.0, 0.0, -0.52),
        ];
        let mut total = 0.0;
        let mut count = 0;
        let allocations = allocations_during(|| {
            for s in &shapes {
                for c in &centres {
                    s.sphere_contacts(c, 0.1, 0.05, &mut |k| {
                        total += k.overlap;
                        count += 1;
                    });
                }
            }
        });
        assert!(count >= 8, "too few contacts exercised: {count}");
        assert!(total.is_finite());
        assert_eq!(allocations, 0);
    }
}
