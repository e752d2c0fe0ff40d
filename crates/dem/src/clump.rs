//! Multi-sphere (clump) particles: a rigid set of overlapping spheres.
//!
//! A [`ClumpTemplate`] is the shape: spheres given in any frame and scale
//! ([`template`]), reduced to the volume-equivalent radius 1, the centre
//! of mass at the origin and the principal axes of inertia as the frame.
//! Its mass properties come from the union of the spheres
//! ([`mass_properties`]: exact for one sphere, otherwise integrated on a
//! grid of lines, exactly along each line). A clump in a world is a
//! template scaled to a volume-equivalent radius, placed and oriented;
//! [`rotation`] integrates its orientation.

pub mod mass_properties;
pub mod rotation;
pub mod template;

pub use mass_properties::{union_mass_properties, MassProperties, LINES_PER_AXIS};
pub use template::{ClumpTemplate, TemplateError, TemplateSphere};
