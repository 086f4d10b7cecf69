//! Views of a map for top-down pictures: the citra_view that shows a whole
//! map, or a region of it, in a picture of a given size.

use super::ffi::{boundary, handle, read_in, write_out};
use super::map::{citra_bounds, citra_map};
use super::render::citra_view;
use super::status::citra_status;
use crate::geometry::{Aabb, Vec2};
use crate::render::fit::fit_view;

/// Fills `*out` with the north-up view of `width` x `height` pixels that
/// shows all of `region` (NULL: the whole map, citra_map_bounds) with at
/// least `margin` blank pixels on every side, ready for
/// citra_scene_render_topdown and citra_scene_write_png. The view is
/// centred on the region; its scale (meters_per_pixel) is that of the
/// tighter side, so the other side shows more than the region. A region
/// of zero width or height (a straight road) is fitted by its other side.
/// CITRA_STATUS_INVALID_ARGUMENT for a size outside 1..=8192, a margin
/// that leaves no pixel, a region that is not finite, has min > max or is
/// a single point; `*out` is unchanged then.
///
/// # Safety
/// `map` is live; `region` is NULL or readable; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_fit_view(
    map: *const citra_map,
    region: *const citra_bounds,
    width: u32,
    height: u32,
    margin: u32,
    out: *mut citra_view,
) -> citra_status {
    boundary(|| {
        let m = handle(map, "map")?;
        super::ffi::non_null(out, "out")?;
        let area = if region.is_null() {
            m.inner.bounds
        } else {
            let r = read_in(region, "region")?;
            Aabb { min: Vec2::new(r.min_x, r.min_y), max: Vec2::new(r.max_x, r.max_y) }
        };
        let v = fit_view(&area, width, height, margin)?;
        write_out(out, citra_view { center_x: v.center.x, center_y: v.center.y, meters_per_pixel: v.meters_per_pixel, width, height }, "out")
    })
}
