//! Plumbing shared by every exported function: the panic boundary, the
//! registry of live handles, and checked access to caller memory.

use std::any::TypeId;
use std::collections::HashMap;
use std::ffi::{c_char, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use super::status::{citra_status, set_last_error, CError};

/// The result of boundary helpers.
pub type CResult<T> = Result<T, CError>;

/// Runs `f`, turning its error or panic into a status and the thread's
/// last error message. No panic crosses into the host.
pub fn boundary(f: impl FnOnce() -> CResult<()>) -> citra_status {
    match catch(f) {
        Ok(()) => citra_status::Ok,
        Err(e) => {
            set_last_error(&e.message);
            e.status
        }
    }
}

/// Runs `f`, turning a panic into a CITRA_STATUS_PANIC error (the thread's
/// last error is left alone: for work on threads other than the caller's).
pub fn catch(f: impl FnOnce() -> CResult<()>) -> CResult<()> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(CError::new(citra_status::Panic, format!("internal error (please report): {what}")))
        }
    }
}

/// A handle given to the host is a token, never an address: tokens come
/// from a counter and are never reused, so a freed handle stays invalid for
/// good (CITRA_STATUS_INVALID_HANDLE) even after its memory is reused for a
/// new object, and one of another type is refused too. The tokens are
/// non-canonical x86-64 addresses (bits 63 and 62 set, bits 61-48 clear),
/// so no real pointer equals one and dereferencing one faults at once.
struct Entry {
    type_id: TypeId,
    object: usize,
}

static LIVE: Mutex<Option<HashMap<usize, Entry>>> = Mutex::new(None);
static NEXT_TOKEN: AtomicUsize = AtomicUsize::new(1);
const TOKEN_TAG: usize = if usize::BITS == 64 { 0xC000_0000_0000_0000u64 as usize } else { 0 };

fn live() -> std::sync::MutexGuard<'static, Option<HashMap<usize, Entry>>> {
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

fn next_token() -> usize {
    let n = NEXT_TOKEN.fetch_add(1, Ordering::Relaxed);
    // 16-byte steps keep tokens looking like aligned pointers to C tools.
    TOKEN_TAG | ((n << 4) & !TOKEN_TAG)
}

/// Moves `value` to the heap and registers it; the host gets a token.
pub fn into_handle<T: 'static>(value: T) -> *mut T {
    let object = Box::into_raw(Box::new(value)) as usize;
    let token = next_token();
    live().get_or_insert_with(HashMap::new).insert(token, Entry { type_id: TypeId::of::<T>(), object });
    token as *mut T
}

fn lookup<T: 'static>(p: *const T) -> Option<*mut T> {
    let guard = live();
    let e = guard.as_ref()?.get(&(p as usize))?;
    (e.type_id == TypeId::of::<T>()).then_some(e.object as *mut T)
}

/// Borrows a handle after checking it is non-NULL and live.
pub fn handle<'a, T: 'static>(p: *const T, what: &str) -> CResult<&'a T> {
    if p.is_null() {
        return Err(CError::new(citra_status::NullPointer, format!("{what} is NULL")));
    }
    match lookup(p) {
        // SAFETY: registered objects are live boxed values until freed.
        Some(object) => Ok(unsafe { &*object }),
        None => Err(CError::new(citra_status::InvalidHandle, format!("{what} is not a live handle (freed already, or not made by this library)"))),
    }
}

/// Frees a handle made by [`into_handle`]; NULL is a no-op. Returns false
/// for a value that is not a live handle of this type (nothing is freed then).
pub fn free_handle<T: 'static>(p: *mut T) -> bool {
    if p.is_null() {
        return true;
    }
    let object = {
        let mut guard = live();
        let Some(map) = guard.as_mut() else { return false };
        match map.get(&(p as usize)) {
            Some(e) if e.type_id == TypeId::of::<T>() => map.remove(&(p as usize)).map(|e| e.object),
            _ => None,
        }
    };
    match object {
        Some(object) => {
            // SAFETY: it was boxed by into_handle and unregistered exactly once.
            drop(unsafe { Box::from_raw(object as *mut T) });
            true
        }
        None => false,
    }
}

/// Refuses a NULL pointer argument.
pub fn non_null<T>(p: *const T, what: &str) -> CResult<()> {
    if p.is_null() {
        Err(CError::new(citra_status::NullPointer, format!("{what} is NULL")))
    } else {
        Ok(())
    }
}

/// Writes an out-parameter (checked non-NULL).
pub fn write_out<T>(p: *mut T, value: T, what: &str) -> CResult<()> {
    non_null(p, what)?;
    // SAFETY: non-NULL and, per the API contract, valid for writes.
    unsafe { p.write(value) };
    Ok(())
}

/// Reads an in-parameter struct (checked non-NULL).
pub fn read_in<T: Copy>(p: *const T, what: &str) -> CResult<T> {
    non_null(p, what)?;
    // SAFETY: non-NULL and, per the API contract, valid for reads.
    Ok(unsafe { p.read() })
}

/// A caller array as a slice; NULL is accepted when `len` is 0.
pub fn slice<'a, T>(p: *const T, len: usize, what: &str) -> CResult<&'a [T]> {
    if len == 0 {
        return Ok(&[]);
    }
    non_null(p, what)?;
    if len > isize::MAX as usize / std::mem::size_of::<T>().max(1) {
        return Err(CError::new(citra_status::InvalidArgument, format!("{what}: length {len} is too large")));
    }
    // SAFETY: non-NULL, and the caller promises `len` readable elements.
    Ok(unsafe { std::slice::from_raw_parts(p, len) })
}

/// A writable caller array; NULL is accepted when `len` is 0.
pub fn slice_mut<'a, T>(p: *mut T, len: usize, what: &str) -> CResult<&'a mut [T]> {
    if len == 0 {
        return Ok(&mut []);
    }
    non_null(p, what)?;
    if len > isize::MAX as usize / std::mem::size_of::<T>().max(1) {
        return Err(CError::new(citra_status::InvalidArgument, format!("{what}: length {len} is too large")));
    }
    // SAFETY: non-NULL, and the caller promises `len` writable elements.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, len) })
}

/// A NUL-terminated UTF-8 string argument.
pub fn string<'a>(p: *const c_char, what: &str) -> CResult<&'a str> {
    non_null(p, what)?;
    // SAFETY: non-NULL and, per the API contract, NUL-terminated.
    let c = unsafe { CStr::from_ptr(p) };
    c.to_str().map_err(|_| CError::new(citra_status::InvalidArgument, format!("{what} is not valid UTF-8")))
}

/// Copies `s` NUL-terminated into a caller buffer; `*out_len` (may be NULL)
/// gets the length without the NUL, also when the buffer is too small.
pub fn copy_string(s: &str, buf: *mut c_char, capacity: usize, out_len: *mut usize) -> CResult<()> {
    if !out_len.is_null() {
        // SAFETY: non-NULL out-param.
        unsafe { *out_len = s.len() };
    }
    if capacity < s.len() + 1 {
        return Err(CError::new(citra_status::BufferTooSmall, format!("buffer of {capacity} bytes, {} needed", s.len() + 1)));
    }
    let dst = slice_mut(buf as *mut u8, capacity, "buf")?;
    dst[..s.len()].copy_from_slice(s.as_bytes());
    dst[s.len()] = 0;
    Ok(())
}

/// Refuses NaN and infinity.
pub fn finite(name: &str, v: f64) -> CResult<f64> {
    crate::error::check_finite(name, v).map_err(Into::into)
}
