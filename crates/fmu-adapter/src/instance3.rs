//! One FMI 3.0 co-simulation instance (step mode: no event mode, no early
//! return, no intermediate updates) behind the [`CoSimulation`] interface:
//! every call checks its status and turns a failure into a [`CallError`]
//! naming the function, the status and the FMU's last logged message.

use std::ffi::{c_char, c_int, c_void, CStr, CString};

use crate::co_simulation::CoSimulation;
use crate::error::{CallError, CallOutcome};
use crate::fmi3::{self, Api, FmuState, Status};
use crate::instance::LogSink;

/// `fmi3LogMessageCallback`: prints each message on stderr (the solver
/// log), keeps the last warning or error for the next [`CallError`].
///
/// # Safety
/// Called by the FMU with `env` the [`LogSink`] given at instantiation and
/// the strings null or NUL-terminated.
unsafe extern "C" fn log_message(
    env: *mut c_void,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
) {
    let text = |p: *const c_char| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: non-null strings from the FMU are NUL-terminated and
            // live for the duration of the call (FMI 3.0, section 2.2.2).
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    let status = Status(status);
    let message = text(message);
    eprintln!("fmu [{}] {status}: {message}", text(category));
    if status != Status::OK {
        // SAFETY: `env` is the address of the instance's boxed `LogSink`,
        // alive until after fmi3FreeInstance (it is dropped with the
        // `Instance3`, whose drop frees the FMU instance first).
        let sink = unsafe { &*(env as *const LogSink) };
        sink.keep(message);
    }
}

/// An instantiated FMI 3.0 FMU, freed (terminated first, once initialised)
/// on drop.
pub struct Instance3 {
    instance: fmi3::Instance,
    initialised: bool,
    /// A call failed: afterwards only fmi3FreeInstance may be called.
    failed: std::cell::Cell<bool>,
    /// A call returned `fmi3Fatal`: afterwards nothing may be called.
    fatal: std::cell::Cell<bool>,
    sink: Box<LogSink>,
    /// Declared last: the library is unloaded after the instance is freed.
    api: Api,
}

impl Instance3 {
    /// `fmi3InstantiateCoSimulation`, not visible, logging on, without
    /// event mode or early return; `resource_path` is the unpacked
    /// `resources/` folder with a trailing `/`.
    pub fn new(
        api: Api,
        name: &str,
        instantiation_token: &str,
        resource_path: &str,
    ) -> Result<Self, CallError> {
        let refused = |why: String| CallError {
            function: "fmi3InstantiateCoSimulation",
            outcome: CallOutcome::Refused(why),
            last_message: None,
        };
        let c_name = CString::new(name).map_err(|_| refused(format!("name {name:?} has a NUL")))?;
        let c_token = CString::new(instantiation_token).map_err(|_| {
            refused(format!(
                "instantiation token {instantiation_token:?} has a NUL"
            ))
        })?;
        let c_resources = CString::new(resource_path)
            .map_err(|_| refused(format!("resource path {resource_path:?} has a NUL")))?;
        let sink = Box::new(LogSink::default());
        // SAFETY: the strings are NUL-terminated and live for the call (FMI
        // 3.0 lets the FMU keep no pointer to them); the environment is the
        // boxed sink, which outlives the instance; the signature is
        // fmi3InstantiateCoSimulation's.
        let instance = unsafe {
            (api.instantiate)(
                c_name.as_ptr(),
                c_token.as_ptr(),
                c_resources.as_ptr(),
                false,
                true,
                false,
                false,
                std::ptr::null(),
                0,
                &*sink as *const LogSink as *mut c_void,
                Some(log_message),
                None,
            )
        };
        if instance.is_null() {
            return Err(CallError {
                function: "fmi3InstantiateCoSimulation",
                outcome: CallOutcome::NoInstance,
                last_message: sink.take(),
            });
        }
        Ok(Self {
            instance,
            initialised: false,
            failed: std::cell::Cell::new(false),
            fatal: std::cell::Cell::new(false),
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
            outcome: CallOutcome::Status3(status),
            last_message: self.sink.take(),
        })
    }

    fn state_functions(&self, function: &'static str) -> Result<fmi3::StateFunctions, CallError> {
        self.api.state.ok_or(CallError {
            function,
            outcome: CallOutcome::Refused("the FMU cannot serialize its state".to_string()),
            last_message: None,
        })
    }
}

impl CoSimulation for Instance3 {
    /// `fmi3SetFloat64` of the `parameters` (they are settable before
    /// initialisation), then `fmi3EnterInitializationMode` and
    /// `fmi3ExitInitializationMode`: the instance is then in step mode.
    fn initialise(&mut self, start_time: f64, parameters: &[(u32, f64)]) -> Result<(), CallError> {
        let (vrs, values): (Vec<u32>, Vec<f64>) = parameters.iter().copied().unzip();
        self.set_real(&vrs, &values)?;
        // SAFETY: `instance` is a live instance of this library (here and in
        // every call below).
        let s = unsafe {
            (self.api.enter_initialization_mode)(self.instance, false, 0.0, start_time, false, 0.0)
        };
        self.check("fmi3EnterInitializationMode", s)?;
        // SAFETY: as above.
        let s = unsafe { (self.api.exit_initialization_mode)(self.instance) };
        self.check("fmi3ExitInitializationMode", s)?;
        self.initialised = true;
        Ok(())
    }

    fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), CallError> {
        assert_eq!(vrs.len(), values.len());
        if vrs.is_empty() {
            return Ok(());
        }
        // SAFETY: both slices hold `vrs.len()` elements (scalars: one value
        // per reference), read by the FMU.
        let s = unsafe {
            (self.api.set_float64)(
                self.instance,
                vrs.as_ptr(),
                vrs.len(),
                values.as_ptr(),
                values.len(),
            )
        };
        self.check("fmi3SetFloat64", s)
    }

    fn get_real(&self, vrs: &[u32], values: &mut [f64]) -> Result<(), CallError> {
        assert_eq!(vrs.len(), values.len());
        // SAFETY: both slices hold `vrs.len()` elements; the FMU writes
        // `values` only.
        let s = unsafe {
            (self.api.get_float64)(
                self.instance,
                vrs.as_ptr(),
                vrs.len(),
                values.as_mut_ptr(),
                values.len(),
            )
        };
        self.check("fmi3GetFloat64", s)
    }

    /// `fmi3DoStep` from `t` by `h`; an FMU that asks to terminate the
    /// simulation or returns early (which it was not allowed to) fails.
    fn do_step(&mut self, t: f64, h: f64) -> Result<(), CallError> {
        let (mut event, mut terminate, mut early) = (false, false, false);
        let mut reached = t;
        // SAFETY: as in `initialise`; the four out-pointers are to locals.
        let s = unsafe {
            (self.api.do_step)(
                self.instance,
                t,
                h,
                true,
                &mut event,
                &mut terminate,
                &mut early,
                &mut reached,
            )
        };
        self.check("fmi3DoStep", s)?;
        if terminate || early {
            self.failed.set(true);
            let why = if terminate {
                "asked to terminate the simulation".to_string()
            } else {
                format!("returned early, at t = {reached} s")
            };
            return Err(CallError {
                function: "fmi3DoStep",
                outcome: CallOutcome::Ended(why),
                last_message: self.sink.take(),
            });
        }
        Ok(())
    }

    fn can_serialize_state(&self) -> bool {
        self.api.state.is_some()
    }

    /// `fmi3GetFMUState`, `fmi3SerializedFMUStateSize`,
    /// `fmi3SerializeFMUState` (and `fmi3FreeFMUState`).
    fn serialize_state(&self) -> Result<Vec<u8>, CallError> {
        let f = self.state_functions("fmi3GetFMUState")?;
        let mut state: FmuState = std::ptr::null_mut();
        // SAFETY: a null `state` asks the FMU to allocate a new one.
        let s = unsafe { (f.get)(self.instance, &mut state) };
        self.check("fmi3GetFMUState", s)?;
        let bytes = (|| {
            let mut size = 0usize;
            // SAFETY: `state` is the FMU's, just returned.
            let s = unsafe { (f.serialized_size)(self.instance, state, &mut size) };
            self.check("fmi3SerializedFMUStateSize", s)?;
            let mut bytes = vec![0u8; size];
            // SAFETY: `bytes` holds `size` bytes, as the FMU asked for.
            let s = unsafe { (f.serialize)(self.instance, state, bytes.as_mut_ptr(), size) };
            self.check("fmi3SerializeFMUState", s)?;
            Ok(bytes)
        })();
        // SAFETY: `state` was allocated by fmi3GetFMUState and is freed once.
        let s = unsafe { (f.free)(self.instance, &mut state) };
        let bytes = bytes?;
        self.check("fmi3FreeFMUState", s)?;
        Ok(bytes)
    }

    /// `fmi3DeserializeFMUState`, `fmi3SetFMUState` (and `fmi3FreeFMUState`).
    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), CallError> {
        let f = self.state_functions("fmi3DeserializeFMUState")?;
        let mut state: FmuState = std::ptr::null_mut();
        // SAFETY: `bytes` holds `bytes.len()` bytes, read only; the FMU
        // allocates the state it returns.
        let s = unsafe { (f.deserialize)(self.instance, bytes.as_ptr(), bytes.len(), &mut state) };
        self.check("fmi3DeserializeFMUState", s)?;
        // SAFETY: `state` is the FMU's, just returned.
        let set = unsafe { (f.set)(self.instance, state) };
        // SAFETY: as in `serialize_state`.
        let freed = unsafe { (f.free)(self.instance, &mut state) };
        self.check("fmi3SetFMUState", set)?;
        self.check("fmi3FreeFMUState", freed)
    }
}

impl Drop for Instance3 {
    fn drop(&mut self) {
        if self.fatal.get() {
            return;
        }
        if self.initialised && !self.failed.get() {
            // SAFETY: a live, initialised instance; its status no longer
            // matters (the messages reach the log through the callback).
            unsafe { (self.api.terminate)(self.instance) };
        }
        // SAFETY: not after fmi3Fatal (above); freed exactly once, before the
        // library is unloaded (`api` is dropped after this body runs).
        unsafe { (self.api.free_instance)(self.instance) };
    }
}
