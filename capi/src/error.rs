//! Result codes, the thread-local last error, and the guard that keeps panics inside.
use std::cell::RefCell;
use std::ffi::{c_char, CString};

/// What a call returns.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PersonaResult {
    Ok = 0,
    /// A null pointer, a bad size or value; the message names it.
    InvalidArgument = 1,
    /// The Vulkan device failed or lacks what the engine needs.
    Vulkan = 2,
    /// A file could not be read or is not what was expected.
    Io = 3,
    /// Valid, but not something this build or avatar can do.
    Unsupported = 4,
    /// A bug in the library (a caught panic); the message says where.
    Internal = 5,
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

/// The message of this thread's last failed call ("" when none). Valid until the next call on
/// this thread.
#[no_mangle]
pub extern "C" fn persona_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

pub(crate) fn set_error(msg: &str) {
    let c = CString::new(msg.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = c);
}

/// A failure: its code and message.
pub(crate) struct Fail(pub PersonaResult, pub String);

impl From<persona_engine::Error> for Fail {
    fn from(e: persona_engine::Error) -> Fail {
        use persona_engine::Error as E;
        let code = match &e {
            E::Vulkan(_) | E::Loader(_) | E::NoDevice | E::DeviceNotFound { .. } | E::MissingFeatures { .. } | E::NoValidationLayer | E::Alloc(_) | E::Limit { .. } => PersonaResult::Vulkan,
            E::Input { .. } | E::File { .. } => PersonaResult::Io,
            _ => PersonaResult::InvalidArgument,
        };
        Fail(code, e.to_string())
    }
}

pub(crate) fn invalid(msg: impl Into<String>) -> Fail {
    Fail(PersonaResult::InvalidArgument, msg.into())
}

/// Runs `f`, turning an error or a panic into a result code and the thread's last error.
pub(crate) fn guard(what: &str, f: impl FnOnce() -> Result<(), Fail>) -> PersonaResult {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(Ok(())) => {
            set_error("");
            PersonaResult::Ok
        }
        Ok(Err(Fail(code, msg))) => {
            set_error(&format!("{what}: {msg}"));
            code
        }
        Err(p) => {
            let msg = p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_default();
            set_error(&format!("{what}: internal error: {msg}"));
            PersonaResult::Internal
        }
    }
}
