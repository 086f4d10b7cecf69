//! Status codes and the thread-local last error message.

use std::cell::RefCell;
use std::ffi::{c_char, CString};

use crate::error::{Error, ErrorKind};

/// The result of every fallible call. Values are fixed and never reused.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum citra_status {
    /// Success.
    Ok = 0,
    /// An argument is out of range, NaN or infinite, or inconsistent.
    InvalidArgument = 1,
    /// A required pointer argument is NULL.
    NullPointer = 2,
    /// An agent id or traffic-light id the scene or map does not know.
    NotFound = 3,
    /// A caller buffer is too small; the needed size was reported.
    BufferTooSmall = 4,
    /// A file could not be read or written.
    Io = 5,
    /// A map file or map geometry is malformed.
    MapFormat = 6,
    /// A model file is not a usable ONNX model.
    ModelFormat = 7,
    /// A model's inputs, outputs or metadata differ from what the runtime expects.
    ModelMismatch = 8,
    /// ONNX Runtime is missing, too old, or failed to start.
    Runtime = 9,
    /// ONNX Runtime failed while running the model.
    Inference = 10,
    /// The model produced NaN or infinite numbers; the scene is unchanged.
    NonFiniteOutput = 11,
    /// The scene has no model but has model-driven agents to step.
    NoModel = 12,
    /// The scene is in use by another thread right now; nothing was done.
    Busy = 13,
    /// A handle that is not live (already freed, or never made by this library).
    InvalidHandle = 14,
    /// A bug inside the library was caught at the boundary; please report it.
    Panic = 15,
}

impl From<ErrorKind> for citra_status {
    fn from(k: ErrorKind) -> Self {
        match k {
            ErrorKind::InvalidArgument => citra_status::InvalidArgument,
            ErrorKind::NotFound => citra_status::NotFound,
            ErrorKind::Io => citra_status::Io,
            ErrorKind::MapFormat => citra_status::MapFormat,
            ErrorKind::ModelFormat => citra_status::ModelFormat,
            ErrorKind::ModelMismatch => citra_status::ModelMismatch,
            ErrorKind::Runtime => citra_status::Runtime,
            ErrorKind::Inference => citra_status::Inference,
            ErrorKind::NonFiniteOutput => citra_status::NonFiniteOutput,
            ErrorKind::NoModel => citra_status::NoModel,
            ErrorKind::BufferTooSmall => citra_status::BufferTooSmall,
        }
    }
}

/// A failure at the C boundary: a status and its message.
#[derive(Debug)]
pub struct CError {
    /// The status returned to C.
    pub status: citra_status,
    /// The message kept as the last error.
    pub message: String,
}

impl CError {
    /// A failure with its status and message.
    pub fn new(status: citra_status, message: impl Into<String>) -> Self {
        CError { status, message: message.into() }
    }
}

impl From<Error> for CError {
    fn from(e: Error) -> Self {
        CError { status: e.kind.into(), message: e.message }
    }
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

pub(crate) fn set_last_error(message: &str) {
    let c = CString::new(message.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = c);
}

c_enum!(citra_status {
    Ok => "ok",
    InvalidArgument => "invalid argument",
    NullPointer => "null pointer",
    NotFound => "not found",
    BufferTooSmall => "buffer too small",
    Io => "i/o error",
    MapFormat => "malformed map",
    ModelFormat => "malformed model",
    ModelMismatch => "model does not match the runtime",
    Runtime => "ONNX Runtime unavailable",
    Inference => "inference failed",
    NonFiniteOutput => "model output not finite",
    NoModel => "scene has no model",
    Busy => "scene busy in another thread",
    InvalidHandle => "invalid handle",
    Panic => "internal error (panic)",
});

/// A static, human-readable name for a status code (never NULL; unknown
/// codes give "unknown status").
#[no_mangle]
pub extern "C" fn citra_status_str(status: u32) -> *const c_char {
    match citra_status::from_value(status) {
        Some(s) => s.c_name(),
        None => c"unknown status".as_ptr(),
    }
}

/// The message of the last failed call on this thread, as a NUL-terminated
/// string (empty when none failed yet). Borrowed: valid until the next
/// failing call on this thread. Successful calls leave it unchanged.
#[no_mangle]
pub extern "C" fn citra_last_error_message() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// Copies the last error message of this thread into `buf` (NUL-terminated,
/// `capacity` bytes). `*out_len` (may be NULL) receives the message length
/// without the NUL. Returns CITRA_STATUS_BUFFER_TOO_SMALL (and the length)
/// when it does not fit; `buf` is then unchanged. `buf` NULL with `capacity`
/// 0 asks for the length only (BUFFER_TOO_SMALL with `*out_len` set); `buf`
/// NULL with a non-zero `capacity` is CITRA_STATUS_NULL_POINTER. Does not
/// itself change the last error.
///
/// # Safety
/// `buf` must point to `capacity` writable bytes (or be NULL with capacity 0).
#[no_mangle]
pub unsafe extern "C" fn citra_last_error(buf: *mut c_char, capacity: usize, out_len: *mut usize) -> citra_status {
    let msg = LAST_ERROR.with(|e| e.borrow().as_bytes().to_vec());
    if !out_len.is_null() {
        // SAFETY: the caller gives a writable usize or NULL.
        unsafe { *out_len = msg.len() };
    }
    if buf.is_null() && capacity > 0 {
        return citra_status::NullPointer;
    }
    if buf.is_null() || capacity < msg.len() + 1 {
        return citra_status::BufferTooSmall;
    }
    // SAFETY: buf holds capacity >= len + 1 bytes.
    unsafe {
        std::ptr::copy_nonoverlapping(msg.as_ptr(), buf as *mut u8, msg.len());
        *buf.add(msg.len()) = 0;
    }
    citra_status::Ok
}
