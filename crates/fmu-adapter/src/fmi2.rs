//! The FMI 2.0 C interface, as far as a co-simulation host calls it: the
//! types of the standard's `fmi2TypesPlatform.h` and `fmi2FunctionTypes.h`,
//! written from the standard (FMI 2.0.4, sections 2.1 and 4), and the
//! functions looked up in an FMU's shared library.

use std::ffi::{c_char, c_int, c_uint, c_void};
use std::path::Path;

use crate::error::LoadError;

pub type Component = *mut c_void;
pub type ComponentEnvironment = *mut c_void;
pub type FmuState = *mut c_void;
pub type ValueReference = c_uint;
pub type Real = f64;
pub type Boolean = c_int;
pub type Byte = c_char;
pub type FmiString = *const c_char;

pub const TRUE: Boolean = 1;
pub const FALSE: Boolean = 0;

/// `fmi2Type`: the interface an instance is created for.
pub const CO_SIMULATION: c_int = 1;

/// `fmi2Status`, as returned by every function.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Status(pub c_int);

impl Status {
    pub const OK: Status = Status(0);
    pub const WARNING: Status = Status(1);
    pub const FATAL: Status = Status(4);

    /// `fmi2OK` and `fmi2Warning` let the host go on; the others do not.
    pub fn is_success(self) -> bool {
        self == Self::OK || self == Self::WARNING
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = match self.0 {
            0 => "fmi2OK",
            1 => "fmi2Warning",
            2 => "fmi2Discard",
            3 => "fmi2Error",
            4 => "fmi2Fatal",
            5 => "fmi2Pending",
            other => return write!(f, "an unknown fmi2Status {other}"),
        };
        f.write_str(name)
    }
}

/// `fmi2CallbackLogger`. The standard declares it variadic (the message is
/// a printf format); it is declared here with the five named arguments only
/// (see the `SAFETY` note where it is defined).
pub type Logger =
    unsafe extern "C" fn(ComponentEnvironment, FmiString, c_int, FmiString, FmiString);

/// `fmi2CallbackFunctions`.
#[repr(C)]
pub struct CallbackFunctions {
    pub logger: Option<Logger>,
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    pub step_finished: Option<unsafe extern "C" fn(ComponentEnvironment, c_int)>,
    pub component_environment: ComponentEnvironment,
}

pub type Instantiate = unsafe extern "C" fn(
    FmiString,
    c_int,
    FmiString,
    FmiString,
    *const CallbackFunctions,
    Boolean,
    Boolean,
) -> Component;
pub type FreeInstance = unsafe extern "C" fn(Component);
pub type SetupExperiment =
    unsafe extern "C" fn(Component, Boolean, Real, Real, Boolean, Real) -> c_int;
pub type ComponentOnly = unsafe extern "C" fn(Component) -> c_int;
pub type GetReal =
    unsafe extern "C" fn(Component, *const ValueReference, usize, *mut Real) -> c_int;
pub type SetReal =
    unsafe extern "C" fn(Component, *const ValueReference, usize, *const Real) -> c_int;
pub type DoStep = unsafe extern "C" fn(Component, Real, Real, Boolean) -> c_int;
pub type GetFmuState = unsafe extern "C" fn(Component, *mut FmuState) -> c_int;
pub type SetFmuState = unsafe extern "C" fn(Component, FmuState) -> c_int;
pub type FreeFmuState = unsafe extern "C" fn(Component, *mut FmuState) -> c_int;
pub type SerializedFmuStateSize = unsafe extern "C" fn(Component, FmuState, *mut usize) -> c_int;
pub type SerializeFmuState = unsafe extern "C" fn(Component, FmuState, *mut Byte, usize) -> c_int;
pub type DeSerializeFmuState =
    unsafe extern "C" fn(Component, *const Byte, usize, *mut FmuState) -> c_int;

/// The state functions, present when the FMU declares
/// `canGetAndSetFMUstate` and `canSerializeFMUstate`.
#[derive(Clone, Copy)]
pub struct StateFunctions {
    pub get: GetFmuState,
    pub set: SetFmuState,
    pub free: FreeFmuState,
    pub serialized_size: SerializedFmuStateSize,
    pub serialize: SerializeFmuState,
    pub deserialize: DeSerializeFmuState,
}

/// An FMU's shared library and the functions the adapter calls.
pub struct Api {
    pub instantiate: Instantiate,
    pub free_instance: FreeInstance,
    pub setup_experiment: SetupExperiment,
    pub enter_initialization_mode: ComponentOnly,
    pub exit_initialization_mode: ComponentOnly,
    pub terminate: ComponentOnly,
    pub get_real: GetReal,
    pub set_real: SetReal,
    pub do_step: DoStep,
    pub state: Option<StateFunctions>,
    /// Kept loaded while the function pointers above are in use; dropped last.
    _library: libloading::Library,
}

impl Api {
    /// Loads the library at `path` and looks up the co-simulation
    /// functions; the state functions only when `with_state`.
    pub fn load(path: &Path, with_state: bool) -> Result<Self, LoadError> {
        // SAFETY: loading a shared library runs its initialisers. The library
        // is the FMU the user named on the command line, which runs with the
        // user's rights anyway (docs/PROTOCOL.md, "Trust"); no other library
        // is affected.
        let library =
            unsafe { libloading::Library::new(path) }.map_err(|source| LoadError::Library {
                library: path.to_path_buf(),
                source,
            })?;
        macro_rules! symbol {
            ($name:literal, $ty:ty) => {{
                // SAFETY: the FMI 2.0 standard fixes the C signature of the
                // function named `$name`; `$ty` is that signature. The
                // pointer is copied out and used only while `library` is
                // held in the returned `Api`.
                let f: Result<libloading::Symbol<'_, $ty>, _> =
                    unsafe { library.get(concat!($name, "\0").as_bytes()) };
                f.map(|s| *s).map_err(|source| LoadError::Symbol {
                    library: path.to_path_buf(),
                    version: "2.0",
                    function: $name,
                    source,
                })
            }};
        }
        let state = if with_state {
            Some(StateFunctions {
                get: symbol!("fmi2GetFMUstate", GetFmuState)?,
                set: symbol!("fmi2SetFMUstate", SetFmuState)?,
                free: symbol!("fmi2FreeFMUstate", FreeFmuState)?,
                serialized_size: symbol!("fmi2SerializedFMUstateSize", SerializedFmuStateSize)?,
                serialize: symbol!("fmi2SerializeFMUstate", SerializeFmuState)?,
                deserialize: symbol!("fmi2DeSerializeFMUstate", DeSerializeFmuState)?,
            })
        } else {
            None
        };
        Ok(Self {
            instantiate: symbol!("fmi2Instantiate", Instantiate)?,
            free_instance: symbol!("fmi2FreeInstance", FreeInstance)?,
            setup_experiment: symbol!("fmi2SetupExperiment", SetupExperiment)?,
            enter_initialization_mode: symbol!("fmi2EnterInitializationMode", ComponentOnly)?,
            exit_initialization_mode: symbol!("fmi2ExitInitializationMode", ComponentOnly)?,
            terminate: symbol!("fmi2Terminate", ComponentOnly)?,
            get_real: symbol!("fmi2GetReal", GetReal)?,
            set_real: symbol!("fmi2SetReal", SetReal)?,
            do_step: symbol!("fmi2DoStep", DoStep)?,
            state,
            _library: library,
        })
    }
}
