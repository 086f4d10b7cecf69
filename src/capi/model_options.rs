//! Loading models with ONNX Runtime session options (threads, graph
//! optimisation), and reading back the options a model was loaded with.

use std::ffi::c_char;
use std::sync::Arc;

use super::ffi::{boundary, handle, into_handle, non_null, slice, string, write_out, CResult};
use super::model::citra_model;
use super::sized::{read_sized, write_sized};
use super::status::citra_status;
use crate::model::{Model, OptimizationLevel, SessionOptions};

/// ONNX Runtime graph optimisation levels (values of
/// citra_model_options.optimization_level).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum citra_optimization_level {
    /// No graph rewrites (for debugging a model).
    Disable = 0,
    /// Constant folding and removal of redundant nodes.
    Basic = 1,
    /// Basic plus node fusions.
    Extended = 2,
    /// Every optimisation, layout changes included (the default, as ONNX Runtime's).
    All = 3,
}

c_enum!(citra_optimization_level <=> OptimizationLevel { Disable => "disable", Basic => "basic", Extended => "extended", All => "all" });

/// ONNX Runtime settings for a model, given when it is loaded. This struct
/// may grow in later versions: set `size = sizeof(citra_model_options)`,
/// fill it with citra_model_options_default, then change what you need.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_model_options {
    /// Set by the caller to sizeof(citra_model_options).
    pub size: usize,
    /// Threads that split the work inside one operator (default 1; 0: ONNX
    /// Runtime's choice, one per core). On 2 shared cores the default pool
    /// was 2x slower than one thread; measure before raising it.
    pub intra_op_threads: u32,
    /// Threads that run independent operators at once (default 1; 0: ONNX
    /// Runtime's choice). Used only with `parallel_execution`.
    pub inter_op_threads: u32,
    /// Run independent branches of the graph in parallel (default false;
    /// the shipped models are one chain of operators).
    pub parallel_execution: bool,
    /// A citra_optimization_level (default CITRA_OPTIMIZATION_LEVEL_ALL).
    pub optimization_level: u32,
    /// Let idle pool threads spin before they sleep (default true, as ONNX
    /// Runtime): lower latency on free cores, CPU taken from the host on
    /// busy ones. Matters only with more than one thread.
    pub allow_spinning: bool,
}

fn to_c(o: &SessionOptions) -> citra_model_options {
    citra_model_options {
        size: std::mem::size_of::<citra_model_options>(),
        intra_op_threads: o.intra_op_threads,
        inter_op_threads: o.inter_op_threads,
        parallel_execution: o.parallel_execution,
        optimization_level: citra_optimization_level::from(o.optimization_level) as u32,
        allow_spinning: o.allow_spinning,
    }
}

/// The options of a call: NULL is the defaults; fields an older, shorter
/// struct lacks keep theirs.
fn options(opts: *const citra_model_options) -> CResult<SessionOptions> {
    let d = SessionOptions::default();
    if opts.is_null() {
        return Ok(d);
    }
    let o = read_sized(opts, to_c(&d), std::mem::size_of::<citra_model_options>(), "opts")?;
    let level = citra_optimization_level::parse(o.optimization_level, "optimization_level")?;
    let s = SessionOptions {
        intra_op_threads: o.intra_op_threads,
        inter_op_threads: o.inter_op_threads,
        parallel_execution: o.parallel_execution,
        optimization_level: level.into(),
        allow_spinning: o.allow_spinning,
    };
    s.check()?;
    Ok(s)
}

fn finish(model: crate::error::Result<Model>, out: *mut *mut citra_model) -> CResult<()> {
    let m = model?;
    write_out(out, into_handle(citra_model { inner: Arc::new(m) }), "out")
}

/// Fills `*out` with the defaults (one intra-op thread, one inter-op
/// thread, sequential execution, every graph optimisation, spinning
/// allowed: what citra_model_load_default and friends use). Set
/// `out->size = sizeof *out` first.
///
/// # Safety
/// `out` points to a citra_model_options whose `size` is set.
#[no_mangle]
pub unsafe extern "C" fn citra_model_options_default(out: *mut citra_model_options) -> citra_status {
    boundary(|| write_sized(out, to_c(&SessionOptions::default()), std::mem::size_of::<citra_model_options>(), "out"))
}

/// As citra_model_load_default, with ONNX Runtime settings (`opts` NULL:
/// the defaults). A thread count over 1024 or an unknown
/// optimization_level is CITRA_STATUS_INVALID_ARGUMENT; `*out` is
/// unchanged on any error. The caller owns `*out` (citra_model_free).
///
/// # Safety
/// `opts` is NULL or a readable citra_model_options with `size` set; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_model_load_default_with_options(opts: *const citra_model_options, out: *mut *mut citra_model) -> citra_status {
    boundary(|| {
        non_null(out, "out")?;
        let o = options(opts)?;
        finish(Model::default_model_with(&o), out)
    })
}

/// As citra_model_load_file, with ONNX Runtime settings (`opts` NULL: the
/// defaults). Errors and ownership as citra_model_load_default_with_options.
///
/// # Safety
/// `path` is NUL-terminated; `opts` is NULL or a readable citra_model_options
/// with `size` set; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_model_load_file_with_options(path: *const c_char, opts: *const citra_model_options, out: *mut *mut citra_model) -> citra_status {
    boundary(|| {
        let p = string(path, "path")?;
        non_null(out, "out")?;
        let o = options(opts)?;
        finish(Model::from_file_with(std::path::Path::new(p), &o), out)
    })
}

/// As citra_model_load_bytes, with ONNX Runtime settings (`opts` NULL: the
/// defaults). Errors and ownership as citra_model_load_default_with_options.
///
/// # Safety
/// `bytes` points to `len` readable bytes; `opts` is NULL or a readable
/// citra_model_options with `size` set; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_model_load_bytes_with_options(bytes: *const u8, len: usize, opts: *const citra_model_options, out: *mut *mut citra_model) -> citra_status {
    boundary(|| {
        let b = slice(bytes, len, "bytes")?;
        non_null(out, "out")?;
        let o = options(opts)?;
        finish(Model::from_bytes_with(b, "model bytes", &o), out)
    })
}

/// The ONNX Runtime settings `model` was loaded with. Set
/// `out->size = sizeof *out` first; an older, shorter struct gets the
/// fields it has.
///
/// # Safety
/// `model` is live; `out` points to a citra_model_options whose `size` is set.
#[no_mangle]
pub unsafe extern "C" fn citra_model_get_options(model: *const citra_model, out: *mut citra_model_options) -> citra_status {
    boundary(|| {
        let m = handle(model, "model")?;
        write_sized(out, to_c(&m.inner.options), std::mem::size_of::<citra_model_options>(), "out")
    })
}
