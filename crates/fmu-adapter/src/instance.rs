//! One FMI 2.0 co-simulation instance behind a safe interface: every call
//! checks its status and turns a failure into a [`CallError`] naming the
//! function, the status and the FMU's last logged message.

use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::sync::Mutex;

use crate::co_simulation::CoSimulation;
use crate::error::{CallError, CallOutcome};
use crate::fmi2::{self, Api, CallbackFunctions, Component, FmuState, Status};

/// What the logger callback writes to: the last message of a warning or
/// worse, for the error that follows it.
#[derive(Default)]
pub(crate) struct LogSink {
    last_problem: Mutex<Option<String>>,
}

impl LogSink {
    /// Keeps `message` as the last problem.
    pub(crate) fn keep(&self, message: String) {
        if let Ok(mut last) = self.last_problem.lock() {
            *last = Some(message);
        }
    }

    /// The last problem kept, if any, taken out.
    pub(crate) fn take(&self) -> Option<String> {
        self.last_problem.lock().ok().and_then(|mut m| m.take())
    }
}

/// `fmi2CallbackLogger`: prints each message on stderr (the solver log),
/// keeps the last warning or error for the next [`CallError`].
///
/// # Safety
/// Called by the FMU with `env` the [`LogSink`] given at instantiation and
/// the other pointers null or NUL-terminated strings. The standard declares
/// the callback variadic; on the platforms the adapter runs on (64-bit Linux,
/// System V and AAPCS64 calling conventions) the named arguments of a
/// variadic call are passed exactly as for this non-variadic function, which
/// reads only those: the format arguments are not read and the message is
/// printed unformatted.
unsafe extern "C" fn logger(
    env: *mut c_void,
    instance: *const c_char,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
) {
    let text = |p: *const c_char| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: non-null strings from the FMU are NUL-terminated (FMI
            // 2.0, section 2.1.2) and live for the duration of the call.
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    let status = Status(status);
    let message = text(message);
    eprintln!(
        "fmu {} [{}] {status}: {message}",
        text(instance),
        text(category)
    );
    if !status.is_success() || status == Status::WARNING {
        // SAFETY: `env` is the address of the instance's boxed `LogSink`,
        // alive until after fmi2FreeInstance (it is dropped with the
        // `Instance`, whose drop frees the FMU instance first).
        let sink = unsafe { &*(env as *const LogSink) };
        if let Ok(mut last) = sink.last_problem.lock() {
            *last = Some(message);
        }
    }
}

unsafe extern "C" fn allocate(n: usize, size: usize) -> *mut c_void {
    // SAFETY: calloc takes any sizes and returns null or zeroed memory of
    // n × size bytes, as fmi2CallbackAllocateMemory must.
    unsafe { libc::calloc(n, size) }
}

unsafe extern "C" fn free(p: *mut c_void) {
    // SAFETY: the FMU frees only what `allocate` (calloc) returned, or null.
    unsafe { libc::free(p) }
}

/// An instantiated FMU, freed (terminated first, once initialised) on drop.
pub struct Instance {
    component: Component,
    initialised: bool,
    /// A call failed: afterwards only fmi2FreeInstance may be called.
    failed: std::cell::Cell<bool>,
    /// A call returned `fmi2Fatal`: afterwards nothing may be called.
    fatal: std::cell::Cell<bool>,
    /// Kept for the instance's lifetime: FMI 2.0 lets the FMU keep the
    /// pointers to the callbacks and the instance name.
    _callbacks: Box<CallbackFunctions>,
    _name: CString,
    sink: Box<LogSink>,
    /// Declared last: the library is unloaded after the instance is freed.
    api: Api,
}

impl Instance {
    /// `fmi2Instantiate` for co-simulation, not visible, logging on.
    pub fn new(api: Api, name: &str, guid: &str, resource_uri: &str) -> Result<Self, CallError> {
        let refused = |why: String| CallError {
            function: "fmi2Instantiate",
            outcome: CallOutcome::Refused(why),
            last_message: None,
        };
        let c_name = CString::new(name).map_err(|_| refused(format!("name {name:?} has a NUL")))?;
        let c_guid = CString::new(guid).map_err(|_| refused(format!("GUID {guid:?} has a NUL")))?;
        let c_uri = CString::new(resource_uri)
            .map_err(|_| refused(format!("resource URI {resource_uri:?} has a NUL")))?;
        let sink = Box::new(LogSink::default());
        let callbacks = Box::new(CallbackFunctions {
            logger: Some(logger),
            allocate_memory: Some(allocate),
            free_memory: Some(free),
            step_finished: None,
            component_environment: &*sink as *const LogSink as *mut c_void,
        });
        // SAFETY: the strings are NUL-terminated and, with the callbacks,
        // outlive the instance (held in the returned value); the signature
        // is fmi2Instantiate's.
        let component = unsafe {
            (api.instantiate)(
                c_name.as_ptr(),
                fmi2::CO_SIMULATION,
                c_guid.as_ptr(),
                c_uri.as_ptr(),
                &*callbacks,
                fmi2::FALSE,
                fmi2::TRUE,
            )
        };
        if component.is_null() {
            return Err(CallError {
                function: "fmi2Instantiate",
                outcome: CallOutcome::NoInstance,
                last_message: sink.last_problem.lock().ok().and_then(|mut m| m.take()),
            });
        }
        Ok(Self {
            component,
            initialised: false,
            failed: std::cell::Cell::new(false),
            fatal: std::cell::Cell::new(false),
            _callbacks: callbacks,
            _name: c_name,
            sink,
            api,
        })
    }

    /// Turns `status` of `function` into a result.
    fn check(&self, function: &'static str, status: c_int) -> Result<(), CallError> {
        let status = Status(status);
        if status.is_success() {
            return Ok(());
        }
        self.failed.set(true);
        self.fatal.set(self.fatal.get() || status == Status::FATAL);
        Err(CallError {
            function,
            outcome: CallOutcome::Status(status),
            last_message: self
                .sink
                .last_problem
                .lock()
                .ok()
                .and_then(|mut m| m.take()),
        })
    }

    /// `fmi2SetupExperiment` (no tolerance, no stop time), then
    /// `fmi2SetReal` of the `parameters`, `fmi2EnterInitializationMode`
    /// and `fmi2ExitInitializationMode`.
    pub fn initialise(
        &mut self,
        start_time: f64,
        parameters: &[(u32, f64)],
    ) -> Result<(), CallError> {
        // SAFETY: `component` is a live instance of this library (here and
        // in every call below).
        let s = unsafe {
            (self.api.setup_experiment)(
                self.component,
                fmi2::FALSE,
                0.0,
                start_time,
                fmi2::FALSE,
                0.0,
            )
        };
        self.check("fmi2SetupExperiment", s)?;
        let (vrs, values): (Vec<u32>, Vec<f64>) = parameters.iter().copied().unzip();
        self.set_real(&vrs, &values)?;
        // SAFETY: as above.
        let s = unsafe { (self.api.enter_initialization_mode)(self.component) };
        self.check("fmi2EnterInitializationMode", s)?;
        // SAFETY: as above.
        let s = unsafe { (self.api.exit_initialization_mode)(self.component) };
        self.check("fmi2ExitInitializationMode", s)?;
        self.initialised = true;
        Ok(())
    }

    /// `fmi2SetReal` of `values[i]` to `vrs[i]`.
    pub fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), CallError> {
        assert_eq!(vrs.len(), values.len());
        if vrs.is_empty() {
            return Ok(());
        }
        // SAFETY: both slices hold `vrs.len()` elements, read by the FMU.
        let s = unsafe {
            (self.api.set_real)(self.component, vrs.as_ptr(), vrs.len(), values.as_ptr())
        };
        self.check("fmi2SetReal", s)
    }

    /// `fmi2GetReal` of `vrs` into `values`.
    pub fn get_real(&self, vrs: &[u32], values: &mut [f64]) -> Result<(), CallError> {
        assert_eq!(vrs.len(), values.len());
        // SAFETY: both slices hold `vrs.len()` elements; the FMU writes
        // `values` only.
        let s = unsafe {
            (self.api.get_real)(self.component, vrs.as_ptr(), vrs.len(), values.as_mut_ptr())
        };
        self.check("fmi2GetReal", s)
    }

    /// `fmi2DoStep` from `t` by `h` \[s\].
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), CallError> {
        // SAFETY: as in `initialise`.
        let s = unsafe { (self.api.do_step)(self.component, t, h, fmi2::TRUE) };
        self.check("fmi2DoStep", s)
    }

    /// Whether the FMU can save and restore its state as bytes.
    pub fn can_serialize_state(&self) -> bool {
        self.api.state.is_some()
    }

    fn state_functions(&self, function: &'static str) -> Result<fmi2::StateFunctions, CallError> {
        self.api.state.ok_or(CallError {
            function,
            outcome: CallOutcome::Refused("the FMU cannot serialize its state".to_string()),
            last_message: None,
        })
    }

    /// `fmi2GetFMUstate`, `fmi2SerializedFMUstateSize`,
    /// `fmi2SerializeFMUstate` (and `fmi2FreeFMUstate`).
    pub fn serialize_state(&self) -> Result<Vec<u8>, CallError> {
        let f = self.state_functions("fmi2GetFMUstate")?;
        let mut state: FmuState = std::ptr::null_mut();
        // SAFETY: a null `state` asks the FMU to allocate a new one.
        let s = unsafe { (f.get)(self.component, &mut state) };
        self.check("fmi2GetFMUstate", s)?;
        let bytes = (|| {
            let mut size = 0usize;
            // SAFETY: `state` is the FMU's, just returned.
            let s = unsafe { (f.serialized_size)(self.component, state, &mut size) };
            self.check("fmi2SerializedFMUstateSize", s)?;
            let mut bytes = vec![0u8; size];
            // SAFETY: `bytes` holds `size` bytes, as the FMU asked for.
            let s = unsafe {
                (f.serialize)(
                    self.component,
                    state,
                    bytes.as_mut_ptr() as *mut fmi2::Byte,
                    size,
                )
            };
            self.check("fmi2SerializeFMUstate", s)?;
            Ok(bytes)
        })();
        // SAFETY: `state` was allocated by fmi2GetFMUstate and is freed once.
        let s = unsafe { (f.free)(self.component, &mut state) };
        let bytes = bytes?;
        self.check("fmi2FreeFMUstate", s)?;
        Ok(bytes)
    }

    /// `fmi2DeSerializeFMUstate`, `fmi2SetFMUstate` (and `fmi2FreeFMUstate`).
    pub fn restore_state(&mut self, bytes: &[u8]) -> Result<(), CallError> {
        let f = self.state_functions("fmi2DeSerializeFMUstate")?;
        let mut state: FmuState = std::ptr::null_mut();
        // SAFETY: `bytes` holds `bytes.len()` bytes, read only; a null
        // `state` asks the FMU to allocate one.
        let s = unsafe {
            (f.deserialize)(
                self.component,
                bytes.as_ptr() as *const fmi2::Byte,
                bytes.len(),
                &mut state,
            )
        };
        self.check("fmi2DeSerializeFMUstate", s)?;
        // SAFETY: `state` is the FMU's, just returned.
        let set = unsafe { (f.set)(self.component, state) };
        // SAFETY: as in `serialize_state`.
        let freed = unsafe { (f.free)(self.component, &mut state) };
        self.check("fmi2SetFMUstate", set)?;
        self.check("fmi2FreeFMUstate", freed)
    }
}

impl CoSimulation for Instance {
    fn initialise(&mut self, start_time: f64, parameters: &[(u32, f64)]) -> Result<(), CallError> {
        Instance::initialise(self, start_time, parameters)
    }

    fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), CallError> {
        Instance::set_real(self, vrs, values)
    }

    fn get_real(&self, vrs: &[u32], values: &mut [f64]) -> Result<(), CallError> {
        Instance::get_real(self, vrs, values)
    }

    fn do_step(&mut self, t: f64, h: f64) -> Result<(), CallError> {
        Instance::do_step(self, t, h)
    }

    fn can_serialize_state(&self) -> bool {
        Instance::can_serialize_state(self)
    }

    fn serialize_state(&self) -> Result<Vec<u8>, CallError> {
        Instance::serialize_state(self)
    }

    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), CallError> {
        Instance::restore_state(self, bytes)
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        if self.fatal.get() {
            return;
        }
        if self.initialised && !self.failed.get() {
            // SAFETY: a live, initialised instance; its status no longer
            // matters (the messages reach the log through the logger).
            unsafe { (self.api.terminate)(self.component) };
        }
        // SAFETY: not after fmi2Fatal (above); freed exactly once, before the library is unloaded
        // (`api` is dropped after this body runs).
        unsafe { (self.api.free_instance)(self.component) };
    }
}
