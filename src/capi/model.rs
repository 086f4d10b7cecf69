//! Loading models.

use std::ffi::c_char;
use std::sync::Arc;

use super::ffi::{boundary, copy_string, free_handle, handle, into_handle, slice, string, write_out};
use super::sized::write_sized;
use super::status::citra_status;
use crate::model::Model;

/// A loaded, checked model. Immutable: one model may serve any number of
/// scenes on any threads at once: it keeps a pool of ONNX Runtime sessions,
/// one per concurrent inference call up to the process's cores (calls past
/// that wait for a free session), so scenes on several threads run their
/// model calls in parallel.
/// Scenes keep the model alive, so it may be freed while scenes use it.
pub struct citra_model {
    pub(crate) inner: Arc<Model>,
}

/// What a model expects and produces (its step rules: citra_scene_get_step_rules).
/// This struct may grow in later versions: set
/// `size = sizeof(citra_model_info)` before citra_model_get_info; the
/// library fills only the fields that fit in `size` bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_model_info {
    /// Set by the caller to sizeof(citra_model_info).
    pub size: usize,
    /// Birdview width in pixels.
    pub raster_width: u32,
    /// Birdview height in pixels.
    pub raster_height: u32,
    /// Birdview channels.
    pub raster_channels: u32,
    /// Metres per birdview pixel.
    pub meters_per_pixel: f64,
    /// The ego's position in the birdview, pixel coordinates (x = column).
    pub ego_col: f64,
    /// The ego's position in the birdview, pixel coordinates (y = row).
    pub ego_row: f64,
    /// Floats per agent in the recurrent state.
    pub recurrent_size: usize,
    /// Floats per agent in the latent noise.
    pub latent_size: usize,
    /// Largest acceleration, m/s^2.
    pub max_acceleration: f64,
    /// Largest deceleration, m/s^2 (positive).
    pub max_deceleration: f64,
    /// Largest steering (slip) angle, radians.
    pub max_steering: f64,
    /// Largest speed, m/s.
    pub max_speed: f64,
}

fn finish(model: crate::error::Result<Model>, out: *mut *mut citra_model) -> super::ffi::CResult<()> {
    super::ffi::non_null(out, "out")?;
    let m = model?;
    write_out(out, into_handle(citra_model { inner: Arc::new(m) }), "out")
}

/// Loads the model embedded in the library (the shipped default).
/// On success `*out` receives a model the caller owns and must release with
/// citra_model_free; on error `*out` is unchanged.
///
/// # Safety
/// `out` is a writable pointer.
#[no_mangle]
pub unsafe extern "C" fn citra_model_load_default(out: *mut *mut citra_model) -> citra_status {
    boundary(|| {
        super::ffi::non_null(out, "out")?;
        finish(Model::default_model(), out)
    })
}

/// Loads an ONNX model file and checks it against the runtime's contract
/// (inputs, outputs, metadata); a mismatch gives CITRA_STATUS_MODEL_MISMATCH
/// with a message naming the field. Ownership as citra_model_load_default.
///
/// # Safety
/// `path` is a NUL-terminated string; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_model_load_file(path: *const c_char, out: *mut *mut citra_model) -> citra_status {
    boundary(|| {
        let p = string(path, "path")?;
        super::ffi::non_null(out, "out")?;
        finish(Model::from_file(std::path::Path::new(p)), out)
    })
}

/// Loads a model from `len` bytes of ONNX (copied; the buffer may be freed
/// afterwards). Ownership as citra_model_load_default.
///
/// # Safety
/// `bytes` points to `len` readable bytes; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_model_load_bytes(bytes: *const u8, len: usize, out: *mut *mut citra_model) -> citra_status {
    boundary(|| {
        let b = slice(bytes, len, "bytes")?;
        super::ffi::non_null(out, "out")?;
        finish(Model::from_bytes(b, "model bytes"), out)
    })
}

/// Releases a model. NULL is a no-op. Scenes made with it keep working.
/// Returns CITRA_STATUS_INVALID_HANDLE for a pointer that is not a live model.
///
/// # Safety
/// No other thread may be using this handle during the call.
#[no_mangle]
pub unsafe extern "C" fn citra_model_free(model: *mut citra_model) -> citra_status {
    boundary(|| {
        if free_handle(model) {
            Ok(())
        } else {
            Err(super::status::CError::new(citra_status::InvalidHandle, "model is not a live handle (freed already?)"))
        }
    })
}

/// Describes a model's raster, state sizes and limits. Set
/// `out->size = sizeof *out` first.
///
/// # Safety
/// `model` is a live model; `out` points to a citra_model_info whose `size` is set.
#[no_mangle]
pub unsafe extern "C" fn citra_model_get_info(model: *const citra_model, out: *mut citra_model_info) -> citra_status {
    boundary(|| {
        let m = handle(model, "model")?;
        let s = &m.inner.spec;
        write_sized(
            out,
            citra_model_info {
                size: 0,
                raster_width: s.raster.width,
                raster_height: s.raster.height,
                raster_channels: s.raster.channels.len() as u32,
                meters_per_pixel: s.raster.meters_per_pixel,
                ego_col: s.raster.ego_col,
                ego_row: s.raster.ego_row,
                recurrent_size: s.recurrent_size,
                latent_size: s.latent_size,
                max_acceleration: s.limits.max_acceleration,
                max_deceleration: s.limits.max_deceleration,
                max_steering: s.limits.max_steering,
                max_speed: s.limits.max_speed,
            },
            std::mem::size_of::<citra_model_info>(),
            "out",
        )
    })
}

/// Copies the model's variant name ("control-itra", "fixture", ...) into
/// `buf`; `*out_len` (may be NULL) gets its length. CITRA_STATUS_BUFFER_TOO_SMALL
/// when it does not fit (the length is still reported).
///
/// # Safety
/// `model` is live; `buf` has `capacity` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn citra_model_variant(model: *const citra_model, buf: *mut c_char, capacity: usize, out_len: *mut usize) -> citra_status {
    boundary(|| copy_string(&handle(model, "model")?.inner.spec.variant, buf, capacity, out_len))
}

/// Copies the name of birdview channel `index` (0-based, in the order of the
/// rendered planes) into `buf`.
///
/// # Safety
/// `model` is live; `buf` has `capacity` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn citra_model_channel_name(model: *const citra_model, index: usize, buf: *mut c_char, capacity: usize, out_len: *mut usize) -> citra_status {
    boundary(|| {
        let m = handle(model, "model")?;
        let ch = m.inner.spec.raster.channels.get(index).ok_or_else(|| {
            super::status::CError::new(citra_status::InvalidArgument, format!("channel index {index} >= {}", m.inner.spec.raster.channels.len()))
        })?;
        copy_string(ch.name(), buf, capacity, out_len)
    })
}
