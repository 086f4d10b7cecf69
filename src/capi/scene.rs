//! Scenes: making and freeing them, and the step. Agents, their reports,
//! lights and conditions (waypoints, target speeds) have modules of their
//! own (`agents`, `reports`, `lights`, `conditions`).

use std::ffi::c_char;
use std::sync::{Mutex, MutexGuard, TryLockError};

use super::ffi::{boundary, free_handle, handle, into_handle, non_null, string, write_out, CResult};
use super::map::citra_map;
use super::model::citra_model;
use super::sized::{check_size, read_sized, read_sized_or, sized_prefix, write_sized};
use super::status::{citra_status, CError};
use crate::render::RasterSpec;
use crate::scene::{EventKinds, Scene, SceneConfig};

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

/// Scene settings. This struct may grow in later versions: set
/// `size = sizeof(citra_scene_config)`, fill it with
/// citra_scene_config_default, then change what you need; fields past an
/// older host's `size` keep their defaults. The first layout ended at
/// `seed`; `event_mask` came with step events.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_scene_config {
    /// Set by the caller to sizeof(citra_scene_config).
    pub size: usize,
    /// Seeds the model's latent noise: the same seed and calls repeat a run bit for bit (default 0).
    pub seed: u64,
    /// The step events the scene records (citra_scene_events): bit
    /// `1u << k` for citra_event_kind k. Default 0xFFFFFFFF: every kind,
    /// kinds added in later versions too; 0 records none.
    pub event_mask: u32,
}

const CONFIG_MIN_SIZE: usize = sized_prefix!(citra_scene_config, event_mask);

fn default_config() -> citra_scene_config {
    citra_scene_config { size: std::mem::size_of::<citra_scene_config>(), seed: SceneConfig::default().seed, event_mask: EventKinds::ALL.0 }
}

/// The caller's config (NULL: the defaults) as the core's settings and the events to record.
fn config_of(config: *const citra_scene_config) -> CResult<(SceneConfig, EventKinds)> {
    let c = read_sized_or(config, default_config(), CONFIG_MIN_SIZE, "config")?;
    Ok((SceneConfig { seed: c.seed }, EventKinds(c.event_mask)))
}

fn new_scene(mut s: Scene, events: EventKinds, out: *mut *mut citra_scene) -> CResult<()> {
    s.set_event_kinds(events);
    write_out(out, into_handle(citra_scene { inner: Mutex::new(s) }), "out")
}

/// The step length and condition rules a scene applies: its model's (from
/// the model's metadata) or, for a scene without a model, the contract's
/// defaults (0.1 s, 2 m, 1 m/s). May grow in later versions: set `size` to
/// `sizeof(citra_step_rules)` before the call; the library fills only the
/// fields that fit in `size` bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_step_rules {
    /// Set by the caller to sizeof(citra_step_rules).
    pub size: usize,
    /// Seconds per citra_scene_step.
    pub dt: f64,
    /// Metres: a waypoint this close to the box centre is passed (and drawn this size).
    pub waypoint_radius: f64,
    /// m/s: a target speed this close counts as reached.
    pub target_speed_tolerance: f64,
}

/// How long the step's parts took, seconds (wall clock; the thread's CPU
/// time too: citra_scene_last_step_profile). This struct may grow in later
/// versions: set `size = sizeof(citra_step_timings)` before the step; the
/// library fills only the fields that fit in `size` bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct citra_step_timings {
    /// Set by the caller to sizeof(citra_step_timings).
    pub size: usize,
    /// Rendering the birdviews.
    pub render: f64,
    /// The model call.
    pub model: f64,
    /// Kinematics, conditions and infraction checks.
    pub kinematics_and_checks: f64,
}

/// A raster spec for scenes without a model (rendering only). This struct
/// may grow in later versions: set `size = sizeof(citra_raster_spec)`;
/// fields past an older host's `size` get their defaults.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_raster_spec {
    /// Set by the caller to sizeof(citra_raster_spec).
    pub size: usize,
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

/// Default scene settings (seed 0, every event kind recorded). Set
/// `out->size = sizeof *out` first; an older, shorter struct gets the
/// fields it has.
///
/// # Safety
/// `out` points to a citra_scene_config whose `size` is set.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_config_default(out: *mut citra_scene_config) -> citra_status {
    boundary(|| write_sized(out, default_config(), CONFIG_MIN_SIZE, "out"))
}

/// Makes a scene on `map`, stepped by `model`, with `config` (NULL =
/// defaults; else its `size` set, and a size below the first layout is
/// CITRA_STATUS_INVALID_ARGUMENT). The scene keeps its own references to
/// the map and model.
/// On success the caller owns `*out` and must release it with
/// citra_scene_free; on error `*out` is unchanged.
///
/// # Safety
/// `model` and `map` are live; `config` NULL or a readable
/// citra_scene_config with `size` set; `out` writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_new(model: *const citra_model, map: *const citra_map, config: *const citra_scene_config, out: *mut *mut citra_scene) -> citra_status {
    boundary(|| {
        let m = handle(model, "model")?;
        let mp = handle(map, "map")?;
        let (cfg, events) = config_of(config)?;
        non_null(out, "out")?;
        new_scene(Scene::new(mp.inner.clone(), m.inner.clone(), cfg), events, out)
    })
}

/// Makes a scene without a model that only renders birdviews of `raster`
/// (the training pipeline's use). Its agents must be host-driven: stepping
/// a model-driven agent gives CITRA_STATUS_NO_MODEL. Ownership as
/// citra_scene_new.
///
/// # Safety
/// `map` is live; `raster` a readable citra_raster_spec with `size` set
/// and a NUL-terminated `channels`; `config` as citra_scene_new; `out` writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_new_render_only(map: *const citra_map, raster: *const citra_raster_spec, config: *const citra_scene_config, out: *mut *mut citra_scene) -> citra_status {
    boundary(|| {
        let mp = handle(map, "map")?;
        let defaults = citra_raster_spec { size: 0, width: 0, height: 0, meters_per_pixel: 0.0, ego_col: 0.0, ego_row: 0.0, channels: std::ptr::null() };
        let r = read_sized(raster, defaults, std::mem::size_of::<citra_raster_spec>(), "raster")?;
        let names: Vec<String> = string(r.channels, "raster.channels")?.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect();
        let spec = RasterSpec::new(r.width, r.height, r.meters_per_pixel, r.ego_col, r.ego_row, &names)?;
        let (cfg, events) = config_of(config)?;
        non_null(out, "out")?;
        new_scene(Scene::without_model(mp.inner.clone(), spec, cfg), events, out)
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

/// Advances the scene by one step of dt seconds (the model's dt, 0.1 s for
/// the shipped models and scenes without a model; see
/// citra_scene_get_step_rules): renders every model-driven agent's
/// birdview, runs the model once for all of them, moves them with the
/// kinematic bicycle model, advances waypoints and target speeds, and checks
/// every agent for infractions; what happened is in citra_scene_events
/// until the next step. `timings` may be NULL; else set its `size` first
/// (a size below the first layout is CITRA_STATUS_INVALID_ARGUMENT, found
/// before the step runs). On any error the scene is left exactly as it was.
///
/// # Safety
/// `scene` is live; `timings` NULL or a citra_step_timings whose `size` is set.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_step(scene: *mut citra_scene, timings: *mut citra_step_timings) -> citra_status {
    boundary(|| {
        let mut s = self::scene(scene)?;
        if !timings.is_null() {
            // A bad size is refused before the step changes anything.
            check_size(timings, std::mem::size_of::<citra_step_timings>(), "timings")?;
        }
        let t = s.step()?;
        if !timings.is_null() {
            let out = citra_step_timings { size: 0, render: t.render, model: t.model, kinematics_and_checks: t.kinematics_and_checks };
            write_sized(timings, out, std::mem::size_of::<citra_step_timings>(), "timings")?;
        }
        Ok(())
    })
}

/// The scene's step length and condition rules (see citra_step_rules). Set
/// `out->size = sizeof(citra_step_rules)` first; a smaller size is
/// CITRA_STATUS_INVALID_ARGUMENT. A host that steps its own simulation in
/// lockstep advances it by `dt` per citra_scene_step.
///
/// # Safety
/// `scene` is live; `out` points to a citra_step_rules (at least
/// `out->size` bytes) whose `size` is set.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_get_step_rules(scene: *const citra_scene, out: *mut citra_step_rules) -> citra_status {
    boundary(|| {
        let r = self::scene(scene)?.rules();
        let rules = citra_step_rules { size: 0, dt: r.dt, waypoint_radius: r.waypoint_radius, target_speed_tolerance: r.target_speed_tolerance };
        write_sized(out, rules, std::mem::size_of::<citra_step_rules>(), "out")
    })
}

/// Scales the latent noise the scene's model-driven agents draw each step
/// (z = `scale` x N(0, I)). 1, the default, samples the model's prior as
/// it was trained (the paper's behaviour: varied, human-like); 0 uses the
/// prior's mean, so each agent acts on what it sees alone and runs no
/// longer depend on the seed; values between give less varied driving.
/// On the shipped model, 0 left the road and collided somewhat less on
/// the evaluation gate and reached slightly fewer waypoints (onnx/EVAL.md,
/// "Latent scale"). `scale` must lie in [0, 4]; anything else (NaN
/// included) is CITRA_STATUS_INVALID_ARGUMENT and changes nothing. Takes
/// effect from the next step.
///
/// # Safety
/// `scene` is live.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_set_latent_scale(scene: *mut citra_scene, scale: f64) -> citra_status {
    boundary(|| {
        self::scene(scene)?.set_latent_scale(scale)?;
        Ok(())
    })
}

/// The scene's latent scale (citra_scene_set_latent_scale).
///
/// # Safety
/// `scene` is live; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_get_latent_scale(scene: *const citra_scene, out: *mut f64) -> citra_status {
    boundary(|| {
        let v = self::scene(scene)?.latent_scale();
        write_out(out, v, "out")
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
