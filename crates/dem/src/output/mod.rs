//! Output writers. Writing reads the world only and never changes contact
//! state (tested).

pub mod vtp;

pub use vtp::{write_bodies_vtp, write_pvd, write_vtp};
