//! Scenes: agents, controls, lights and the step.

use std::ffi::c_char;
use std::sync::{Mutex, MutexGuard, TryLockError};

use super::ffi::{boundary, finite, free_handle, handle, into_handle, read_in, slice, slice_mut, string, write_out, CResult};
use super::map::{citra_map, citra_point};
use super::model::citra_model;
use super::status::{citra_status, CError};
use crate::geometry::Vec2;
use crate::kinematics::State;
use crate::map::LightState;
use crate::render::RasterSpec;
use crate::scene::{Agent, AgentConfig, ControlMode, Scene, SceneConfig};

/// A scene: agents on a map stepped by a model. Not for concurrent use: one
/// thread at a time may call functions on a scene; a call that finds the
/// scene in use by another thread returns CITRA_STATUS_BUSY and does
/// nothing. Different scenes may be used from different threads at once,
/// sharing maps and models.
pub struct citra_scene {
    inner: Mutex<Scene>,
}

impl citra_scene {
    pub(crate) fn lock(&self) -> CResult<MutexGuard<'_, Scene>> {
        match self.inner.try_lock() {
            Ok(g) => Ok(g),
            Err(TryLockError::WouldBlock) => Err(CError::new(citra_status::Busy, "the scene is being used by another thread")),
            // A panic inside a call was caught at the boundary; the scene's
            // own invariants hold between statements, so keep going.
            Err(TryLockError::Poisoned(p)) => Ok(p.into_inner()),
        }
    }
}

pub(crate) fn scene<'a>(p: *const citra_scene) -> CResult<MutexGuard<'a, Scene>> {
    handle(p, "scene")?.lock()
}

/// An agent's kinematic state: box centre, heading, speed.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct citra_agent_state {
    /// Box centre, metres east.
    pub x: f64,
    /// Box centre, metres north.
    pub y: f64,
    /// Radians counter-clockwise from +x (east).
    pub heading: f64,
    /// m/s, >= 0 (agents do not reverse).
    pub speed: f64,
}

/// An agent's body.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_agent_config {
    /// Box length, metres.
    pub length: f64,
    /// Box width, metres.
    pub width: f64,
    /// Distance from the box centre back to the rear axle, metres (> 0).
    pub rear_axle_offset: f64,
}

/// Who drives an agent (values of the `mode` arguments).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum citra_control_mode {
    /// The model drives it.
    Model = 0,
    /// The host sets its state every step; model agents still see it.
    Host = 1,
}

/// Traffic-light states (values of the `state` arguments).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum citra_light_state {
    /// Dark / not in operation.
    Off = 0,
    /// Stop.
    Red = 1,
    /// About to turn red.
    Yellow = 2,
    /// Go.
    Green = 3,
}

/// Scene settings.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_scene_config {
    /// Seeds the model's latent noise: the same seed and calls repeat a run bit for bit.
    pub seed: u64,
}

/// Everything about one agent after the last step.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_agent_report {
    /// The agent's id.
    pub id: u64,
    /// Its state.
    pub state: citra_agent_state,
    /// A citra_control_mode value.
    pub mode: u32,
    /// Waypoints in its list.
    pub waypoints_total: u64,
    /// Waypoints reached so far (the current one is index `waypoints_reached`).
    pub waypoints_reached: u64,
    /// Whether it has a target speed.
    pub has_target_speed: bool,
    /// The target speed, m/s (0 without one).
    pub target_speed: f64,
    /// |speed - target| <= 1 m/s at the last step.
    pub target_speed_reached: bool,
    /// The target was reached at some step since it was set.
    pub target_speed_ever_reached: bool,
    /// Its box overlaps another agent's at the last step.
    pub collision: bool,
    /// The lowest id among the agents it overlaps (0 when none).
    pub collided_with: u64,
    /// Its box lies more than 0.5 m outside the drivable area.
    pub off_road: bool,
    /// It entered a stop line while the light was red, at the last step.
    pub red_light: bool,
    /// Steps in collision since it was added.
    pub collision_steps: u64,
    /// Steps off road since it was added.
    pub off_road_steps: u64,
    /// Red lights run since it was added.
    pub red_light_violations: u64,
}

/// How long the last step's parts took, seconds.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct citra_step_timings {
    /// Rendering the birdviews.
    pub render: f64,
    /// The model call.
    pub model: f64,
    /// Kinematics, conditions and infraction checks.
    pub kinematics_and_checks: f64,
}

/// A raster spec for scenes without a model (rendering only).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_raster_spec {
    /// Pixels across.
    pub width: u32,
    /// Pixels down.
    pub height: u32,
    /// Metres per pixel.
    pub meters_per_pixel: f64,
    /// The ego's column (pixel coordinate).
    pub ego_col: f64,
    /// The ego's row (pixel coordinate).
    pub ego_row: f64,
    /// Comma-separated channel names, e.g. "drivable_area,ego,waypoint".
    pub channels: *const c_char,
}

fn report(a: &Agent) -> citra_agent_report {
    citra_agent_report {
        id: a.id,
        state: citra_agent_state { x: a.state.x, y: a.state.y, heading: a.state.heading, speed: a.state.speed },
        mode: match a.mode {
            ControlMode::Model => citra_control_mode::Model as u32,
            ControlMode::Host => citra_control_mode::Host as u32,
        },
        waypoints_total: a.waypoints.len() as u64,
        waypoints_reached: a.waypoint_index as u64,
        has_target_speed: a.target_speed.is_some(),
        target_speed: a.target_speed.unwrap_or(0.0),
        target_speed_reached: a.target_speed_reached,
        target_speed_ever_reached: a.target_speed_ever_reached,
        collision: a.infractions.collision,
        collided_with: a.infractions.collided_with.unwrap_or(0),
        off_road: a.infractions.off_road,
        red_light: a.infractions.red_light,
        collision_steps: a.totals.collision_steps,
        off_road_steps: a.totals.off_road_steps,
        red_light_violations: a.totals.red_light_violations,
    }
}

fn mode(m: u32) -> CResult<ControlMode> {
    match m {
        0 => Ok(ControlMode::Model),
        1 => Ok(ControlMode::Host),
        other => Err(CError::new(citra_status::InvalidArgument, format!("mode {other} is not a citra_control_mode"))),
    }
}

fn light_state(v: u32) -> CResult<LightState> {
    match v {
        0 => Ok(LightState::Off),
        1 => Ok(LightState::Red),
        2 => Ok(LightState::Yellow),
        3 => Ok(LightState::Green),
        other => Err(CError::new(citra_status::InvalidArgument, format!("state {other} is not a citra_light_state"))),
    }
}

fn state(s: &citra_agent_state) -> State {
    State { x: s.x, y: s.y, heading: s.heading, speed: s.speed }
}

/// Default scene settings (seed 0).
///
/// # Safety
/// `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_config_default(out: *mut citra_scene_config) -> citra_status {
    boundary(|| write_out(out, citra_scene_config { seed: SceneConfig::default().seed }, "out"))
}

/// Default agent body: a 4.5 m x 1.9 m car, rear axle 1.4 m behind the centre.
///
/// # Safety
/// `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_agent_config_default(out: *mut citra_agent_config) -> citra_status {
    boundary(|| {
        let d = AgentConfig::default();
        write_out(out, citra_agent_config { length: d.length, width: d.width, rear_axle_offset: d.rear_axle_offset }, "out")
    })
}

/// Makes a scene on `map`, stepped by `model`, with `config` (NULL =
/// defaults). The scene keeps its own references to the map and model.
/// On success the caller owns `*out` and must release it with
/// citra_scene_free; on error `*out` is unchanged.
///
/// # Safety
/// `model` and `map` are live; `config` NULL or readable; `out` writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_new(model: *const citra_model, map: *const citra_map, config: *const citra_scene_config, out: *mut *mut citra_scene) -> citra_status {
    boundary(|| {
        let m = handle(model, "model")?;
        let mp = handle(map, "map")?;
        let cfg = if config.is_null() { SceneConfig::default() } else { SceneConfig { seed: read_in(config, "config")?.seed } };
        super::ffi::non_null(out, "out")?;
        let s = Scene::new(mp.inner.clone(), m.inner.clone(), cfg);
        write_out(out, into_handle(citra_scene { inner: Mutex::new(s) }), "out")
    })
}

/// Makes a scene without a model that only renders birdviews of `raster`
/// (the training pipeline's use). Its agents must be host-driven: stepping
/// a model-driven agent gives CITRA_STATUS_NO_MODEL. Ownership as
/// citra_scene_new.
///
/// # Safety
/// `map` is live; `raster` readable with a NUL-terminated `channels`; `out` writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_new_render_only(map: *const citra_map, raster: *const citra_raster_spec, config: *const citra_scene_config, out: *mut *mut citra_scene) -> citra_status {
    boundary(|| {
        let mp = handle(map, "map")?;
        let r = read_in(raster, "raster")?;
        let names: Vec<String> = string(r.channels, "raster.channels")?.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect();
        let spec = RasterSpec::new(r.width, r.height, r.meters_per_pixel, r.ego_col, r.ego_row, &names)?;
        let cfg = if config.is_null() { SceneConfig::default() } else { SceneConfig { seed: read_in(config, "config")?.seed } };
        super::ffi::non_null(out, "out")?;
        let s = Scene::without_model(mp.inner.clone(), spec, cfg);
        write_out(out, into_handle(citra_scene { inner: Mutex::new(s) }), "out")
    })
}

/// Releases a scene and its agents. NULL is a no-op.
/// CITRA_STATUS_INVALID_HANDLE for a pointer that is not a live scene.
///
/// # Safety
/// No other thread may be using this scene during the call.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_free(scene: *mut citra_scene) -> citra_status {
    boundary(|| {
        if free_handle(scene) {
            // Its map's tiles go too when this scene held the map last.
            crate::render::tiles::TileCache::release_unused();
            Ok(())
        } else {
            Err(CError::new(citra_status::InvalidHandle, "scene is not a live handle (freed already?)"))
        }
    })
}

/// Adds an agent with body `config` (NULL = default car), initial `state`
/// and control `mode` (a citra_control_mode). `*out_id` receives its id;
/// ids start at 1 and are never reused in a scene. Its recurrent state
/// starts at zero; it has no waypoints and no target speed.
///
/// # Safety
/// `scene` is live; `config` NULL or readable; `state` readable; `out_id` writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_add_agent(scene: *mut citra_scene, config: *const citra_agent_config, initial: *const citra_agent_state, mode_value: u32, out_id: *mut u64) -> citra_status {
    boundary(|| {
        let mut s = self::scene(scene)?;
        let cfg = if config.is_null() {
            AgentConfig::default()
        } else {
            let c = read_in(config, "config")?;
            AgentConfig { length: c.length, width: c.width, rear_axle_offset: c.rear_axle_offset }
        };
        let st = state(&read_in(initial, "state")?);
        let m = mode(mode_value)?;
        super::ffi::non_null(out_id, "out_id")?;
        let id = s.add_agent(cfg, st, m)?;
        write_out(out_id, id, "out_id")
    })
}

/// Removes an agent. CITRA_STATUS_NOT_FOUND for an unknown id.
///
/// # Safety
/// `scene` is live.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_remove_agent(scene: *mut citra_scene, id: u64) -> citra_status {
    boundary(|| Ok(self::scene(scene)?.remove_agent(id)?))
}

/// Sets an agent's state: host-driven agents before each step; for a
/// model-driven agent it is a teleport (its recurrent state is kept).
///
/// # Safety
/// `scene` is live; `state` readable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_set_agent_state(scene: *mut citra_scene, id: u64, new_state: *const citra_agent_state) -> citra_status {
    boundary(|| {
        let st = state(&read_in(new_state, "state")?);
        Ok(self::scene(scene)?.set_state(id, st)?)
    })
}

/// Sets the states of `count` agents at once (`ids[k]` gets `states[k]`), as
/// a host does for its agents every step. All are checked first: on error
/// no state changes.
///
/// # Safety
/// `scene` is live; `ids` and `states` hold `count` elements (NULL when 0).
#[no_mangle]
pub unsafe extern "C" fn citra_scene_set_agent_states(scene: *mut citra_scene, ids: *const u64, states: *const citra_agent_state, count: usize) -> citra_status {
    boundary(|| {
        let ids = slice(ids, count, "ids")?;
        let sts: Vec<State> = slice(states, count, "states")?.iter().map(state).collect();
        let mut s = self::scene(scene)?;
        s.set_states(ids, &sts)?;
        Ok(())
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
            parsed.push(light_state(*v).map_err(|e| CError::new(e.status, format!("light {k}: {}", e.message)))?);
        }
        let mut s = self::scene(scene)?;
        s.set_lights(&parsed)?;
        Ok(())
    })
}

/// Switches who drives an agent (`mode` is a citra_control_mode).
///
/// # Safety
/// `scene` is live.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_set_control_mode(scene: *mut citra_scene, id: u64, mode_value: u32) -> citra_status {
    boundary(|| {
        let m = mode(mode_value)?;
        Ok(self::scene(scene)?.set_mode(id, m)?)
    })
}

/// Replaces an agent's waypoints with `count` points (copied; 0 clears).
/// The first is shown to the model until the agent comes within 2 m, then
/// the next, in order.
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
/// within 1 m/s.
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
        let st = light_state(state_value)?;
        Ok(self::scene(scene)?.set_light(id, st)?)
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

/// Advances the scene by 0.1 s: renders every model-driven agent's
/// birdview, runs the model once for all of them, moves them with the
/// kinematic bicycle model, advances waypoints and target speeds, and checks
/// every agent for infractions. `timings` may be NULL. On any error the
/// scene is left exactly as it was.
///
/// # Safety
/// `scene` is live; `timings` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_step(scene: *mut citra_scene, timings: *mut citra_step_timings) -> citra_status {
    boundary(|| {
        let t = self::scene(scene)?.step()?;
        if !timings.is_null() {
            write_out(timings, citra_step_timings { render: t.render, model: t.model, kinematics_and_checks: t.kinematics_and_checks }, "timings")?;
        }
        Ok(())
    })
}

/// Steps taken and the number of agents.
///
/// # Safety
/// `scene` is live; the out-pointers are NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_counts(scene: *const citra_scene, out_steps: *mut u64, out_agents: *mut usize) -> citra_status {
    boundary(|| {
        let s = self::scene(scene)?;
        if !out_steps.is_null() {
            write_out(out_steps, s.steps(), "out_steps")?;
        }
        if !out_agents.is_null() {
            write_out(out_agents, s.agent_count(), "out_agents")?;
        }
        Ok(())
    })
}

/// One agent's report.
///
/// # Safety
/// `scene` is live; `out` writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_get_agent(scene: *const citra_scene, id: u64, out: *mut citra_agent_report) -> citra_status {
    boundary(|| {
        let s = self::scene(scene)?;
        let r = report(s.agent(id)?);
        write_out(out, r, "out")
    })
}

/// Reports of all agents in ascending id order into `out` (room for
/// `capacity`); `*out_len` receives the number of agents. With too little
/// room: CITRA_STATUS_BUFFER_TOO_SMALL, `*out_len` set, `out` unchanged.
///
/// # Safety
/// `scene` is live; `out` holds `capacity` reports; `out_len` writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_get_agents(scene: *const citra_scene, out: *mut citra_agent_report, capacity: usize, out_len: *mut usize) -> citra_status {
    boundary(|| {
        let s = self::scene(scene)?;
        let n = s.agent_count();
        write_out(out_len, n, "out_len")?;
        if capacity < n {
            return Err(CError::new(citra_status::BufferTooSmall, format!("room for {capacity} reports, the scene has {n} agents")));
        }
        let dst = slice_mut(out, n, "out")?;
        for (d, a) in dst.iter_mut().zip(s.agents()) {
            *d = report(a);
        }
        Ok(())
    })
}

/// Exports an agent's recurrent state into `out` (`len` must equal the
/// model's recurrent_size; see citra_model_info), for checkpoints.
///
/// # Safety
/// `scene` is live; `out` holds `len` floats.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_get_recurrent_state(scene: *const citra_scene, id: u64, out: *mut f32, len: usize) -> citra_status {
    boundary(|| {
        let s = self::scene(scene)?;
        let h = s.recurrent_state(id)?;
        if len != h.len() {
            return Err(CError::new(citra_status::InvalidArgument, format!("len is {len}, the recurrent state has {} floats", h.len())));
        }
        slice_mut(out, len, "out")?.copy_from_slice(h);
        Ok(())
    })
}

/// Imports an agent's recurrent state (`len` floats, finite, the model's
/// recurrent_size).
///
/// # Safety
/// `scene` is live; `values` holds `len` floats.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_set_recurrent_state(scene: *mut citra_scene, id: u64, values: *const f32, len: usize) -> citra_status {
    boundary(|| {
        let h = slice(values, len, "values")?.to_vec();
        Ok(self::scene(scene)?.set_recurrent_state(id, &h)?)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{LoadOptions, Map, MapParts};
    use crate::geometry::Vec2;
    use std::sync::Arc;

    #[test]
    fn a_scene_in_use_elsewhere_answers_busy() {
        let parts = MapParts { drivable: vec![vec![Vec2::new(0.0, 0.0), Vec2::new(10.0, 0.0), Vec2::new(10.0, 10.0)]], ..Default::default() };
        let map = Arc::new(Map::new(parts, "t", &LoadOptions::default()).unwrap());
        let s = Scene::without_model(map, RasterSpec::standard(), SceneConfig::default());
        let handle = super::super::ffi::into_handle(citra_scene { inner: Mutex::new(s) });
        let guard = super::super::ffi::handle(handle, "scene").unwrap().inner.lock().unwrap();
        let mut steps = 0u64;
        let addr = handle as usize;
        let status = std::thread::spawn(move || {
            let mut steps = 0u64;
            unsafe { citra_scene_counts(addr as *const citra_scene, &mut steps, std::ptr::null_mut()) }
        })
        .join()
        .unwrap();
        assert_eq!(status, citra_status::Busy);
        drop(guard);
        assert_eq!(unsafe { citra_scene_counts(handle, &mut steps, std::ptr::null_mut()) }, citra_status::Ok);
        assert_eq!(unsafe { citra_scene_free(handle) }, citra_status::Ok);
    }
}
