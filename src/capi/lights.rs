//! Traffic lights: set by the host (one or all), or run by the map's own
//! programs.

use std::ffi::c_char;

use super::ffi::{boundary, slice, string};
use super::scene::{citra_scene, scene};
use super::status::{citra_status, CError};
use crate::map::LightState;

/// Traffic-light states (values of the `state` arguments).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum citra_light_state {
    /// Dark / not in operation: not drawn in birdviews or pictures, never a
    /// red-light violation. Every light of a new scene is OFF until the host
    /// sets it or the map's programs run (citra_scene_run_light_programs); a
    /// light that no program controls stays OFF (Lanelet2 and geometry maps
    /// have no programs until citra_map_load_light_programs gives them some).
    Off = 0,
    /// Stop.
    Red = 1,
    /// About to turn red.
    Yellow = 2,
    /// Go.
    Green = 3,
}

c_enum!(citra_light_state <=> LightState { Off => "off", Red => "red", Yellow => "yellow", Green => "green" });

/// Sets one traffic light (`state` is a citra_light_state). Setting any
/// light hands all lights to the host (stops the map's programs).
/// CITRA_STATUS_NOT_FOUND when the map has no such light.
///
/// # Safety
/// `scene` is live; `light_id` is NUL-terminated.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_set_light_state(scene: *mut citra_scene, light_id: *const c_char, state_value: u32) -> citra_status {
    boundary(|| {
        let id = string(light_id, "light_id")?;
        let st: LightState = citra_light_state::parse(state_value, "state")?.into();
        Ok(self::scene(scene)?.set_light(id, st)?)
    })
}

/// Sets every light of the map at once: `states[k]` (a citra_light_state)
/// for light index k (see citra_map_light_id); `count` must be the map's
/// light count. Hands the lights to the host like citra_scene_set_light_state.
///
/// # Safety
/// `scene` is live; `states` holds `count` values (NULL when 0).
#[no_mangle]
pub unsafe extern "C" fn citra_scene_set_light_states(scene: *mut citra_scene, states: *const u32, count: usize) -> citra_status {
    boundary(|| {
        let vals = slice(states, count, "states")?;
        let mut parsed = Vec::with_capacity(count);
        for (k, v) in vals.iter().enumerate() {
            parsed.push(citra_light_state::parse(*v, "state").map(LightState::from).map_err(|e| CError::new(e.status, format!("light {k}: {}", e.message)))?);
        }
        let mut s = self::scene(scene)?;
        s.set_lights(&parsed)?;
        Ok(())
    })
}

/// Lets the map's own light programs run every light (`on` = true) from
/// scene time, or hands them back to the host (false). Maps without
/// programs give CITRA_STATUS_INVALID_ARGUMENT for true.
///
/// # Safety
/// `scene` is live.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_run_light_programs(scene: *mut citra_scene, on: bool) -> citra_status {
    boundary(|| Ok(self::scene(scene)?.run_light_programs(on)?))
}
