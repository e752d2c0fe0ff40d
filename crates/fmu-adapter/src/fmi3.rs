//! The FMI 3.0 C interface, as far as a co-simulation host in step mode
//! calls it: the types of the standard's `fmi3PlatformTypes.h` and
//! `fmi3FunctionTypes.h`, written from the standard (FMI 3.0, sections 2.2
//! and 4), and the functions looked up in an FMU's shared library.

use std::ffi::{c_char, c_int, c_void};
use std::path::Path;

use crate::error::LoadError;

pub type Instance = *mut c_void;
pub type InstanceEnvironment = *mut c_void;
pub type FmuState = *mut c_void;
pub type ValueReference = u32;
pub type Float64 = f64;
/// `fmi3Boolean` is C's `bool`, which Rust's `bool` matches.
pub type Boolean = bool;
pub type Byte = u8;
pub type FmiString = *const c_char;

/// `fmi3Status`, as returned by every function.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Status(pub c_int);

impl Status {
    pub const OK: Status = Status(0);
    pub const WARNING: Status = Status(1);
    pub const FATAL: Status = Status(4);

    /// `fmi3OK` and `fmi3Warning` let the host go on; the others do not.
    pub fn is_success(self) -> bool {
        self == Self::OK || self == Self::WARNING
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = match self.0 {
            0 => "fmi3OK",
            1 => "fmi3Warning",
            2 => "fmi3Discard",
            3 => "fmi3Error",
            4 => "fmi3Fatal",
            other => return write!(f, "an unknown fmi3Status {other}"),
        };
        f.write_str(name)
    }
}

/// `fmi3LogMessageCallback` (not variadic in FMI 3.0).
pub type LogMessage = unsafe extern "C" fn(InstanceEnvironment, c_int, FmiString, FmiString);

/// `fmi3IntermediateUpdateCallback`; the adapter passes none.
pub type IntermediateUpdate = unsafe extern "C" fn(
    InstanceEnvironment,
    Float64,
    Boolean,
    Boolean,
    Boolean,
    Boolean,
    *mut Boolean,
    *mut Float64,
);

pub type InstantiateCoSimulation = unsafe extern "C" fn(
    FmiString,
    FmiString,
    FmiString,
    Boolean,
    Boolean,
    Boolean,
    Boolean,
    *const ValueReference,
    usize,
    InstanceEnvironment,
    Option<LogMessage>,
    Option<IntermediateUpdate>,
) -> Instance;
pub type FreeInstance = unsafe extern "C" fn(Instance);
pub type EnterInitializationMode =
    unsafe extern "C" fn(Instance, Boolean, Float64, Float64, Boolean, Float64) -> c_int;
pub type InstanceOnly = unsafe extern "C" fn(Instance) -> c_int;
pub type GetFloat64 =
    unsafe extern "C" fn(Instance, *const ValueReference, usize, *mut Float64, usize) -> c_int;
pub type SetFloat64 =
    unsafe extern "C" fn(Instance, *const ValueReference, usize, *const Float64, usize) -> c_int;
pub type DoStep = unsafe extern "C" fn(
    Instance,
    Float64,
    Float64,
    Boolean,
    *mut Boolean,
    *mut Boolean,
    *mut Boolean,
    *mut Float64,
) -> c_int;
pub type GetFmuState = unsafe extern "C" fn(Instance, *mut FmuState) -> c_int;
pub type SetFmuState = unsafe extern "C" fn(Instance, FmuState) -> c_int;
pub type FreeFmuState = unsafe extern "C" fn(Instance, *mut FmuState) -> c_int;
pub type SerializedFmuStateSize = unsafe extern "C" fn(Instance, FmuState, *mut usize) -> c_int;
pub type SerializeFmuState = unsafe extern "C" fn(Instance, FmuState, *mut Byte, usize) -> c_int;
pub type DeserializeFmuState =
    unsafe extern "C" fn(Instance, *const Byte, usize, *mut FmuState) -> c_int;

/// The state functions, present when the FMU declares
/// `canGetAndSetFMUState` and `canSerializeFMUState`.
#[derive(Clone, Copy)]
pub struct StateFunctions {
    pub get: GetFmuState,
    pub set: SetFmuState,
    pub free: FreeFmuState,
    pub serialized_size: SerializedFmuStateSize,
    pub serialize: SerializeFmuState,
    pub deserialize: DeserializeFmuState,
}

/// An FMI 3.0 FMU's shared library and the functions the adapter calls.
pub struct Api {
    pub instantiate: InstantiateCoSimulation,
    pub free_instance: FreeInstance,
    pub enter_initialization_mode: EnterInitializationMode,
    pub exit_initialization_mode: InstanceOnly,
    pub terminate: InstanceOnly,
    pub get_float64: GetFloat64,
    pub set_float64: SetFloat64,
    pub do_step: DoStep,
    pub state: Option<StateFunctions>,
    /// Kept loaded while the function pointers above are in use; dropped last.
    _library: libloading::Library,
}

impl Api {
    /// Loads the library at `path` and looks up the co-simulation
    /// functions; the state functions only when `with_state`.
    pub fn load(path: &Path, with_state: bool) -> Result<Self, LoadError> {
        // SAFETY: as for FMI 2.0 (`crate::fmi2::Api::load`): the library is
        // the FMU the user named, running with the user's rights.
        let library =
            unsafe { libloading::Library::new(path) }.map_err(|source| LoadError::Library {
                library: path.to_path_buf(),
                source,
            })?;
        macro_rules! symbol {
            ($name:literal, $ty:ty) => {{
                // SAFETY: the FMI 3.0 standard fixes the C signature of the
                // function named `$name`; `$ty` is that signature. The
                // pointer is copied out and used only while `library` is
                // held in the returned `Api`.
                let f: Result<libloading::Symbol<'_, $ty>, _> =
                    unsafe { library.get(concat!($name, "\0").as_bytes()) };
                f.map(|s| *s).map_err(|source| LoadError::Symbol {
                    library: path.to_path_buf(),
                    version: "3.0",
                    function: $name,
                    source,
                })
            }};
        }
        let state = if with_state {
            Some(StateFunctions {
                get: symbol!("fmi3GetFMUState", GetFmuState)?,
                set: symbol!("fmi3SetFMUState", SetFmuState)?,
                free: symbol!("fmi3FreeFMUState", FreeFmuState)?,
                serialized_size: symbol!("fmi3SerializedFMUStateSize", SerializedFmuStateSize)?,
                serialize: symbol!("fmi3SerializeFMUState", SerializeFmuState)?,
                deserialize: symbol!("fmi3DeserializeFMUState", DeserializeFmuState)?,
            })
        } else {
            None
        };
        Ok(Self {
            instantiate: symbol!("fmi3InstantiateCoSimulation", InstantiateCoSimulation)?,
            free_instance: symbol!("fmi3FreeInstance", FreeInstance)?,
            enter_initialization_mode: symbol!(
                "fmi3EnterInitializationMode",
                EnterInitializationMode
            )?,
            exit_initialization_mode: symbol!("fmi3ExitInitializationMode", InstanceOnly)?,
            terminate: symbol!("fmi3Terminate", InstanceOnly)?,
            get_float64: symbol!("fmi3GetFloat64", GetFloat64)?,
            set_float64: symbol!("fmi3SetFloat64", SetFloat64)?,
            do_step: symbol!("fmi3DoStep", DoStep)?,
            state,
            _library: library,
        })
    }
}
