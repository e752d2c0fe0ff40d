//! Scene files shared by the orchestrator and both servers.
//!
//! A scene is a TOML file (see `configs/`). [`load()`] parses it, reporting type
//! errors and unknown keys by key path, then [`validate()`] checks every physical
//! rule and reports each problem as `path: rule, got value`. The orchestrator
//! hands servers a resolved JSON copy ([`Scene::to_resolved_json`]) whose
//! SHA-256 is the scene digest checked in the protocol handshake.
//! [`load_with_overrides`] edits keys of the file before deserialising (sweeps,
//! studies, `cosim run --set`); [`presets`] are named sets of them kept in
//! the scene file (`cosim run --preset fast`).

#![forbid(unsafe_code)]

pub mod digest;
pub mod load;
pub mod overrides;
pub mod prescribed;
pub mod presets;
pub mod schema;
pub mod templates;
pub mod validate;
pub mod wheel;

pub use digest::scene_digest;
pub use load::{load, load_resolved_json, LoadError};
pub use overrides::load_with_overrides;
pub use schema::*;
pub use validate::{validate, Issue};
