//! Controls: an agent's waypoints and target speed.

use super::ffi::{boundary, finite, slice};
use super::map::citra_point;
use super::scene::{citra_scene, scene};
use super::status::citra_status;
use crate::geometry::Vec2;

/// Replaces an agent's waypoints with `count` points (copied; 0 clears).
/// The first is shown to the model until the agent comes within the
/// waypoint radius (2 m unless the model says otherwise; see
/// citra_scene_get_step_rules), then the next, in order.
///
/// # Safety
/// `scene` is live; `points` holds `count` points (NULL when 0).
#[no_mangle]
pub unsafe extern "C" fn citra_scene_set_waypoints(scene: *mut citra_scene, id: u64, points: *const citra_point, count: usize) -> citra_status {
    boundary(|| {
        let pts: Vec<Vec2> = slice(points, count, "points")?.iter().map(|p| Vec2::new(p.x, p.y)).collect();
        Ok(self::scene(scene)?.set_waypoints(id, &pts)?)
    })
}

/// Sets an agent's target speed in m/s (0 to 200). It counts as reached
/// within the target-speed tolerance (1 m/s unless the model says otherwise;
/// see citra_scene_get_step_rules).
///
/// # Safety
/// `scene` is live.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_set_target_speed(scene: *mut citra_scene, id: u64, speed: f64) -> citra_status {
    boundary(|| {
        let v = finite("speed", speed)?;
        Ok(self::scene(scene)?.set_target_speed(id, Some(v))?)
    })
}

/// Clears an agent's target speed: it returns to the model's prior behaviour.
///
/// # Safety
/// `scene` is live.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_clear_target_speed(scene: *mut citra_scene, id: u64) -> citra_status {
    boundary(|| Ok(self::scene(scene)?.set_target_speed(id, None)?))
}
