//! The run's node-counter segment, created owner-only.
//!
//! iceoryx2 0.10 numbers the nodes of a domain with a counter in a shared
//! memory segment, `/dev/shm/<prefix>node.<version>.global_mgmt`, that the
//! first node creates and then opens to every user (mode 0666, applied
//! explicitly, so a umask does not narrow it). Another local user who opens
//! it in the moment before the run removes those bits keeps a descriptor,
//! and by writing into it stops every later node of the run from starting.
//!
//! [`create_owner_only`] closes that window: before the party's node is
//! built it creates the segment itself, with the same name, layout and
//! version mark iceoryx2 writes, but owner-only from its first moment
//! (written while 0200, readable 0600 once initialised; the segment never
//! has group or other bits). iceoryx2 then finds it and opens it as its
//! own. The segment outlives the process (as iceoryx2's does) and is
//! removed with the run's other resources ([`crate::cleanup`]).

use iceoryx2::prelude::{Config, FileName, SemanticString, ZeroCopySend};
use iceoryx2_bb_concurrency::atomic::AtomicU32;
use iceoryx2_bb_elementary::package_version::PackageVersion;
use iceoryx2_cal::dynamic_storage::posix_shared_memory::{Builder, Configuration, Storage};
use iceoryx2_cal::dynamic_storage::{DynamicStorage, DynamicStorageBuilder};
use iceoryx2_cal::named_concept::{NamedConceptBuilder, NamedConceptConfiguration};

/// The segment's contents, laid out as iceoryx2's own (one `u32` counter).
#[derive(Debug, Default, ZeroCopySend)]
#[repr(C)]
struct NodeCounter {
    node_counter: AtomicU32,
}

/// Why the segment could not be created or opened.
#[derive(Debug, thiserror::Error)]
#[error("cannot create the run's node-counter segment {name} owner-only: {detail}")]
pub struct NodeCounterError {
    /// The segment's file name under `/dev/shm`.
    pub name: String,
    /// What iceoryx2's storage layer reported.
    pub detail: String,
}

/// The segment's name (what iceoryx2 calls its global management segment).
const NAME: &[u8] = b"node";

/// The name of the type iceoryx2 0.10 stores in it.
const ICEORYX2_TYPE: &str = "iceoryx2::node::global_management_segment::State";

/// Creates the run's node-counter segment owner-only, or opens it when
/// another party of the run already did; `config` is the run's iceoryx2
/// configuration. Call it before the party's node is created.
pub fn create_owner_only(config: &Config) -> Result<(), NodeCounterError> {
    let version = PackageVersion::get();
    let mut suffix = config.global.node.global_mgmt_suffix;
    let marked = suffix.insert_bytes(
        0,
        format!(
            ".{}_{}_{}",
            version.major(),
            version.minor(),
            version.patch()
        )
        .as_bytes(),
    );
    let name = FileName::new(NAME).expect("a valid file name");
    let file = format!("{}node{}", config.global.prefix, suffix);
    let failed = |detail: String| NodeCounterError {
        name: file.clone(),
        detail,
    };
    marked.map_err(|e| failed(format!("{e:?}")))?;
    let mut storage_config = Configuration::<NodeCounter>::default()
        .prefix(&config.global.prefix)
        .suffix(&suffix)
        .path_hint(config.global.root_path());
    // The file name carries a hash of the stored type's name: name it as
    // iceoryx2 does, so both mean the same file.
    // SAFETY: `NodeCounter` has the layout of the type so named (one
    // `AtomicU32`, `repr(C)`), and this process only creates the segment as
    // that type and drops its handle; iceoryx2 opens it as its own.
    #[allow(unsafe_code)]
    unsafe {
        <Storage<NodeCounter> as DynamicStorage<NodeCounter>>::__internal_set_type_name_in_config(
            &mut storage_config,
            ICEORYX2_TYPE,
        );
    }
    Builder::<NodeCounter>::new(&name)
        .config(&storage_config)
        .has_ownership(false)
        .enable_global_access(false)
        .timeout(config.global.creation_timeout)
        .initializer(|_, _| true)
        .open_or_create()
        .map(drop)
        .map_err(|e| failed(e.to_string()))
}
