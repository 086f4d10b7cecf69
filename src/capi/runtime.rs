//! Library version and ONNX Runtime loading.

use std::ffi::c_char;
use std::path::Path;

use super::ffi::{boundary, copy_string, string};
use super::status::citra_status;

/// Major version of this header.
pub const CITRA_VERSION_MAJOR: u32 = 0;
/// Minor version of this header.
pub const CITRA_VERSION_MINOR: u32 = 1;
/// Patch version of this header.
pub const CITRA_VERSION_PATCH: u32 = 0;

/// The loaded library's version, "MAJOR.MINOR.PATCH" (static, never NULL).
/// Compare with the CITRA_VERSION_* macros to detect a header/library mismatch.
#[no_mangle]
pub extern "C" fn citra_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr() as *const c_char
}

/// Loads ONNX Runtime. `path` is the full path of `libonnxruntime.so`, or
/// NULL to search: the environment variable CITRA_ONNXRUNTIME (or
/// ORT_DYLIB_PATH), then the folder of `libcitra.so`, then the loader's
/// search path. Optional: loading a model searches the same way. ONNX
/// Runtime loads once per process; calling again with the same or a NULL
/// path is a no-op, with another path CITRA_STATUS_RUNTIME. Needs ONNX
/// Runtime 1.24 or newer. Thread-safe.
///
/// # Safety
/// `path` is NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn citra_runtime_init(path: *const c_char) -> citra_status {
    boundary(|| {
        let p = if path.is_null() { None } else { Some(string(path, "path")?) };
        crate::model::runtime::init(p.map(Path::new))?;
        Ok(())
    })
}

/// Copies the path ONNX Runtime was loaded from into `buf` (see
/// citra_last_error for the buffer rules). CITRA_STATUS_RUNTIME when it is
/// not loaded yet.
///
/// # Safety
/// `buf` points to `capacity` writable bytes; `out_len` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn citra_runtime_path(buf: *mut c_char, capacity: usize, out_len: *mut usize) -> citra_status {
    boundary(|| {
        let p = crate::model::runtime::loaded_from()
            .ok_or_else(|| super::status::CError::new(citra_status::Runtime, "ONNX Runtime is not loaded"))?;
        copy_string(&p.display().to_string(), buf, capacity, out_len)
    })
}

/// Copies the runtime's model contract and condition rules, as one JSON
/// object, into `buf` (see citra_last_error for the buffer rules): format
/// and version of the `citra.spec` metadata, dt, the waypoint radius, the
/// target-speed tolerance and what happens after a target is reached, the
/// standard raster and every channel name, input and output names and
/// shapes. Training pipelines read it instead of copying the constants.
///
/// # Safety
/// `buf` points to `capacity` writable bytes; `out_len` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn citra_contract_json(buf: *mut c_char, capacity: usize, out_len: *mut usize) -> citra_status {
    boundary(|| copy_string(&crate::model::spec::contract_json(), buf, capacity, out_len))
}
