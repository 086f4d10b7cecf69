//! Finding and loading ONNX Runtime (`libonnxruntime.so`) at run time.
//!
//! Search order, first hit wins:
//! 1. the path given to `citra_runtime_init` / [`init`];
//! 2. the environment variable `CITRA_ONNXRUNTIME` (or ort's `ORT_DYLIB_PATH`);
//! 3. `libonnxruntime.so` in the folder of the binary that holds this library
//!    (`libcitra.so`, or the executable it is linked into);
//! 4. the plain name `libonnxruntime.so`, through the dynamic loader's
//!    search path (LD_LIBRARY_PATH, RUNPATH).
//!
//! The library can be loaded once per process; later calls only report it.

use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use ort::environment::Environment;

use crate::error::{Error, ErrorKind, Result};

/// The oldest ONNX Runtime accepted (ort's `api-24` feature).
pub const MIN_ORT_MINOR: u32 = 24;

static ENV: OnceLock<Environment> = OnceLock::new();
static LOADED_FROM: OnceLock<PathBuf> = OnceLock::new();
static INIT_LOCK: Mutex<()> = Mutex::new(());

/// Loads ONNX Runtime from `path`, or searches for it when `None`.
pub fn init(path: Option<&Path>) -> Result<()> {
    let _guard = INIT_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    if ENV.get().is_some() {
        return match (path, LOADED_FROM.get()) {
            (Some(p), Some(l)) if canonical(p) != canonical(l) => Err(Error::new(
                ErrorKind::Runtime,
                format!("ONNX Runtime is already loaded from {}; a process can load it only once", l.display()),
            )),
            _ => Ok(()),
        };
    }
    let candidates: Vec<PathBuf> = match path {
        Some(p) => vec![p.to_path_buf()],
        None => default_candidates(),
    };
    let mut failures = Vec::new();
    for c in &candidates {
        if c.components().count() > 1 && !c.exists() {
            failures.push(format!("{}: no such file", c.display()));
            continue;
        }
        match ort::init_from(c) {
            Ok(builder) => {
                let env = builder
                    .with_name("citra")
                    .build()
                    .map_err(|e| Error::new(ErrorKind::Runtime, format!("ONNX Runtime from {} failed to start: {e}", c.display())))?;
                let _ = ENV.set(env);
                let _ = LOADED_FROM.set(c.clone());
                return Ok(());
            }
            Err(e) => failures.push(describe(c, &e)),
        }
    }
    Err(Error::new(
        ErrorKind::Runtime,
        format!(
            "ONNX Runtime (libonnxruntime.so, version 1.{MIN_ORT_MINOR} or newer) could not be loaded: {}. \
             Fetch it with scripts/fetch_onnxruntime.sh, then pass its path to citra_runtime_init or set CITRA_ONNXRUNTIME",
            failures.join("; ")
        ),
    ))
}

fn describe(path: &Path, e: &ort::LoadDynamicError) -> String {
    match e {
        ort::LoadDynamicError::BadVersion { version_str, .. } => {
            format!("{} is version {version_str}, older than 1.{MIN_ORT_MINOR}", path.display())
        }
        other => other.to_string(),
    }
}

fn canonical(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())
}

fn default_candidates() -> Vec<PathBuf> {
    let mut out = Vec::new();
    for var in ["CITRA_ONNXRUNTIME", "ORT_DYLIB_PATH"] {
        if let Some(v) = std::env::var_os(var) {
            if !v.is_empty() {
                out.push(PathBuf::from(v));
            }
        }
    }
    if let Some(dir) = own_dir() {
        out.push(dir.join("libonnxruntime.so"));
    }
    out.push(PathBuf::from("libonnxruntime.so"));
    out
}

/// The folder of the shared object (or executable) this code lives in.
fn own_dir() -> Option<PathBuf> {
    let mut info: libc::Dl_info = unsafe { std::mem::zeroed() };
    let addr = own_dir as *const libc::c_void;
    // SAFETY: dladdr only reads the loader's tables and fills `info`.
    let ok = unsafe { libc::dladdr(addr, &mut info) };
    if ok == 0 || info.dli_fname.is_null() {
        return None;
    }
    // SAFETY: dli_fname is a NUL-terminated string owned by the loader.
    let name = unsafe { std::ffi::CStr::from_ptr(info.dli_fname) };
    let path = canonical(Path::new(std::ffi::OsStr::from_bytes(name.to_bytes())));
    path.parent().map(Path::to_path_buf)
}

/// The loaded environment, searching for the library first if needed.
pub fn environment() -> Result<&'static Environment> {
    if let Some(e) = ENV.get() {
        return Ok(e);
    }
    init(None)?;
    ENV.get().ok_or_else(|| Error::new(ErrorKind::Runtime, "ONNX Runtime is not loaded"))
}

/// Where ONNX Runtime was loaded from, if it was.
pub fn loaded_from() -> Option<&'static Path> {
    LOADED_FROM.get().map(PathBuf::as_path)
}
