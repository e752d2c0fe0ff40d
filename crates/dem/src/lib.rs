//! `cosim-dem`: the discrete element (soil) engine of the co-simulation.
//!
//! Spheres of one material interact through a contact law chosen per scene
//! ([`contact`]: Hertz–Mindlin, JKR cohesion, linear spring–dashpot, rolling
//! resistance CDT/EPSD) and with kinematic rigid bodies ([`body`]) whose
//! surfaces come from [`geometry`]. [`world::World`] holds the state and
//! steps it ([`integrate`], [`neighbour`]); [`bed`] generates and caches
//! settled beds; [`stability`] checks time steps and guards runs; [`energy`]
//! closes the energy balance; [`output`] writes ParaView files; [`bench`](mod@bench)
//! measures stepping cost; [`coordination`] counts contacts per particle of a
//! packing; [`memory`] estimates a world's size before it exists.
//!
//! Units are SI throughout.

pub mod bed;
pub mod bench;
pub mod body;
pub mod clump;
pub mod contact;
pub mod coordination;
pub mod domain;
pub mod energy;
pub mod geometry;
pub mod integrate;
pub mod material;
pub mod memory;
pub mod mesh_bench;
pub mod neighbour;
pub mod output;
pub mod rng;
mod simd;
pub mod stability;
pub mod world;

pub use body::{Body, BodyId, BodyMotion, BodyState, IntervalWrench, Pose};
pub use material::{Material, PairProperties};
pub use world::{NormalModel, ParticleInit, RollingModel, World, WorldConfig};
