//! Pictures: birdviews (what the model sees) and colour top-down views.

use std::ffi::c_char;

use super::ffi::{boundary, read_in, slice, slice_mut, string, write_out};
use super::scene::{scene, citra_scene};
use super::status::{citra_status, CError};
use crate::geometry::Vec2;
use crate::render::topdown::{copy_rgba, TopdownView};

/// A window of the world for a top-down picture (north up).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_view {
    /// Centre of the picture, metres east.
    pub center_x: f64,
    /// Centre of the picture, metres north.
    pub center_y: f64,
    /// Metres per pixel (> 0).
    pub meters_per_pixel: f64,
    /// Picture width, pixels (1 to 8192).
    pub width: u32,
    /// Picture height, pixels (1 to 8192).
    pub height: u32,
}

/// Floats in one birdview of this scene (channels x height x width).
///
/// # Safety
/// `scene` is live; `out` writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_birdview_len(scene_ptr: *const citra_scene, out: *mut usize) -> citra_status {
    boundary(|| {
        let n = scene(scene_ptr)?.raster().len();
        write_out(out, n, "out")
    })
}

/// Renders agent `id`'s birdview as the model would see it now into `out`:
/// `len` floats (must be the birdview length: less is
/// CITRA_STATUS_BUFFER_TOO_SMALL, more CITRA_STATUS_INVALID_ARGUMENT), planes in channel order, each
/// plane row-major with row 0 at the top (ahead of the ego), values in [0, 1].
/// A view draws at most the 64 other agents nearest to the ego (no training
/// segment holds more; only views of cars packed by the hundred have more).
///
/// # Safety
/// `scene` is live; `out` holds `len` floats.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_render_birdview(scene_ptr: *mut citra_scene, id: u64, out: *mut f32, len: usize) -> citra_status {
    boundary(|| {
        let mut s = scene(scene_ptr)?;
        let dst = slice_mut(out, len, "out")?;
        Ok(s.render_birdview(id, dst)?)
    })
}

/// Renders the birdviews of `count` agents (ids in `ids`) one after the
/// other into `out` (`len` = count x birdview length floats; less is
/// CITRA_STATUS_BUFFER_TOO_SMALL, more CITRA_STATUS_INVALID_ARGUMENT).
///
/// # Safety
/// `scene` is live; `ids` holds `count` ids; `out` holds `len` floats.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_render_birdviews(scene_ptr: *mut citra_scene, ids: *const u64, count: usize, out: *mut f32, len: usize) -> citra_status {
    boundary(|| {
        let mut s = scene(scene_ptr)?;
        let ids = slice(ids, count, "ids")?;
        let per = s.raster().len();
        let need = count.checked_mul(per).ok_or_else(|| CError::new(citra_status::InvalidArgument, format!("{count} birdviews overflow the address space")))?;
        if len < need {
            return Err(CError::new(citra_status::BufferTooSmall, format!("len is {len}, {count} birdviews need {need}")));
        }
        if len != need {
            return Err(CError::new(citra_status::InvalidArgument, format!("len is {len}, {count} birdviews need exactly {need}")));
        }
        for id in ids {
            s.agent(*id)?;
        }
        let dst = slice_mut(out, len, "out")?;
        // One neighbour grid for the batch (not a scan of the scene per view).
        s.render_birdviews(ids, dst)?;
        Ok(())
    })
}

fn view(v: *const citra_view) -> super::ffi::CResult<TopdownView> {
    let v = read_in(v, "view")?;
    Ok(TopdownView { center: Vec2::new(v.center_x, v.center_y), meters_per_pixel: v.meters_per_pixel, width: v.width, height: v.height })
}

/// Draws a colour top-down picture of the scene (map, lights, agents,
/// waypoints) into `rgba`: `view.height` rows of `stride` bytes, each pixel
/// 4 bytes R, G, B, A (straight alpha). `stride` >= 4 x width.
///
/// # Safety
/// `scene` is live; `view` readable; `rgba` holds `stride` x height bytes.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_render_topdown(scene_ptr: *const citra_scene, view_ptr: *const citra_view, rgba: *mut u8, stride: usize) -> citra_status {
    boundary(|| {
        let v = view(view_ptr)?;
        if stride < v.width as usize * 4 {
            return Err(CError::new(citra_status::InvalidArgument, format!("stride {stride} is less than 4 x width = {}", v.width as usize * 4)));
        }
        let len = stride.checked_mul(v.height as usize).ok_or_else(|| CError::new(citra_status::InvalidArgument, "stride x height overflows"))?;
        // Check the buffer before drawing: a picture can be 8192 x 8192.
        let dst = slice_mut(rgba, len, "rgba")?;
        let s = scene(scene_ptr)?;
        let pm = s.render_topdown(&v)?;
        copy_rgba(&pm, dst, stride);
        Ok(())
    })
}

/// Writes a top-down picture of the scene to a PNG file.
///
/// # Safety
/// `scene` is live; `view` readable; `path` NUL-terminated.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_write_png(scene_ptr: *const citra_scene, view_ptr: *const citra_view, path: *const c_char) -> citra_status {
    boundary(|| {
        let v = view(view_ptr)?;
        let p = string(path, "path")?;
        let s = scene(scene_ptr)?;
        let pm = s.render_topdown(&v)?;
        pm.save_png(p).map_err(|e| CError::new(citra_status::Io, format!("{p}: {e}")))
    })
}
