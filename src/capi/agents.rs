//! Agents: adding and removing them, their bodies, states, control modes,
//! host actions and recurrent states.

use super::ffi::{boundary, non_null, read_in, slice, slice_mut, write_out};
use super::scene::{citra_scene, scene};
use super::sized::{read_sized_or, write_sized};
use super::status::{citra_status, CError};
use crate::kinematics::{Action, State};
use crate::scene::{AgentConfig, ControlMode};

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

/// An agent's body. This struct may grow in later versions: set
/// `size = sizeof(citra_agent_config)` and fill it with
/// citra_agent_config_default before changing what you need; fields past
/// an older host's `size` keep their defaults.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_agent_config {
    /// Set by the caller to sizeof(citra_agent_config).
    pub size: usize,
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
    /// The host sets its action (citra_scene_set_agent_action) and the step
    /// moves it with the library's kinematics and the model's limits, as it
    /// moves model-driven agents: a player's car, an RL policy. Model agents
    /// see it.
    HostAction = 2,
}

c_enum!(citra_control_mode <=> ControlMode { Model => "model", Host => "host", HostAction => "host action" });

/// An action of the kinematic bicycle, as the model outputs it: what the
/// step applies to a CITRA_CONTROL_MODE_HOST_ACTION agent.
///
/// One step of dt (citra_model_info's limits apply, see below):
/// `v' = clamp(v + acceleration dt, 0, max_speed)`,
/// `x' = x + v' cos(heading + steering) dt`, `y' = y + v' sin(heading + steering) dt`,
/// `heading' = heading + v' / rear_axle_offset * sin(steering) dt`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct citra_agent_action {
    /// m/s^2; positive speeds up. Clamped into
    /// [-max_deceleration, max_acceleration] by the step.
    pub acceleration: f64,
    /// Radians: the slip angle of the velocity at the box centre, positive
    /// to the left (counter-clockwise). Clamped into
    /// [-max_steering, max_steering] by the step.
    pub steering: f64,
}

fn state(s: &citra_agent_state) -> State {
    State { x: s.x, y: s.y, heading: s.heading, speed: s.speed }
}

fn default_config() -> citra_agent_config {
    let d = AgentConfig::default();
    citra_agent_config { size: std::mem::size_of::<citra_agent_config>(), length: d.length, width: d.width, rear_axle_offset: d.rear_axle_offset }
}

/// Default agent body: a 4.5 m x 1.9 m car, rear axle 1.4 m behind the
/// centre. Set `out->size = sizeof *out` first.
///
/// # Safety
/// `out` points to a citra_agent_config whose `size` is set.
#[no_mangle]
pub unsafe extern "C" fn citra_agent_config_default(out: *mut citra_agent_config) -> citra_status {
    boundary(|| write_sized(out, default_config(), std::mem::size_of::<citra_agent_config>(), "out"))
}

/// Adds an agent with body `config` (NULL = default car; else its `size`
/// set), initial `state`
/// and control `mode` (a citra_control_mode). `*out_id` receives its id;
/// ids start at 1 and are never reused in a scene. Its recurrent state
/// starts at zero; it has no waypoints and no target speed.
///
/// # Safety
/// `scene` is live; `config` NULL or a readable citra_agent_config with
/// `size` set; `state` readable; `out_id` writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_add_agent(scene: *mut citra_scene, config: *const citra_agent_config, initial: *const citra_agent_state, mode_value: u32, out_id: *mut u64) -> citra_status {
    boundary(|| {
        let mut s = self::scene(scene)?;
        let c = read_sized_or(config, default_config(), std::mem::size_of::<citra_agent_config>(), "config")?;
        let cfg = AgentConfig { length: c.length, width: c.width, rear_axle_offset: c.rear_axle_offset };
        let st = state(&read_in(initial, "state")?);
        let m: ControlMode = citra_control_mode::parse(mode_value, "mode")?.into();
        non_null(out_id, "out_id")?;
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

/// Switches who drives an agent (`mode` is a citra_control_mode). An agent
/// switched into CITRA_CONTROL_MODE_HOST_ACTION starts with the zero action.
///
/// # Safety
/// `scene` is live.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_set_control_mode(scene: *mut citra_scene, id: u64, mode_value: u32) -> citra_status {
    boundary(|| {
        let m: ControlMode = citra_control_mode::parse(mode_value, "mode")?.into();
        Ok(self::scene(scene)?.set_mode(id, m)?)
    })
}

/// Sets the action the next steps apply to host-action agent `id`
/// (CITRA_CONTROL_MODE_HOST_ACTION): the step integrates it with the
/// library's kinematic bicycle and clamps it into the model's limits
/// (citra_model_info: max_acceleration, max_deceleration, max_steering,
/// max_speed; a render-only scene applies the defaults 4, 8, 0.5 rad and
/// 40 m/s), exactly as it does the model's actions. The action is held: each
/// step applies the last one set until another is set; an agent entering the
/// mode starts with the zero action (keeps its speed, drives straight).
/// Host-action agents move in the same step as model agents, from the same
/// instant: model agents see them where they were before the step.
///
/// Errors: CITRA_STATUS_INVALID_ARGUMENT for a NaN or infinite value or an
/// agent in another control mode, CITRA_STATUS_NOT_FOUND for an unknown id;
/// on error the held action is unchanged.
///
/// # Safety
/// `scene` is live; `action` readable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_set_agent_action(scene: *mut citra_scene, id: u64, action: *const citra_agent_action) -> citra_status {
    boundary(|| {
        let a = read_in(action, "action")?;
        Ok(self::scene(scene)?.set_action(id, Action { acceleration: a.acceleration, steering: a.steering })?)
    })
}

/// Sets the actions of `count` host-action agents at once (`ids[k]` gets
/// `actions[k]`), as citra_scene_set_agent_action does for one. All are
/// checked first: on error no action changes.
///
/// # Safety
/// `scene` is live; `ids` and `actions` hold `count` elements (NULL when 0).
#[no_mangle]
pub unsafe extern "C" fn citra_scene_set_agent_actions(scene: *mut citra_scene, ids: *const u64, actions: *const citra_agent_action, count: usize) -> citra_status {
    boundary(|| {
        let ids = slice(ids, count, "ids")?;
        let acts: Vec<Action> =
            slice(actions, count, "actions")?.iter().map(|a| Action { acceleration: a.acceleration, steering: a.steering }).collect();
        Ok(self::scene(scene)?.set_actions(ids, &acts)?)
    })
}

/// Writes the action the next step applies to host-action agent `id` into
/// `*out`: the one last set, clamped into the limits (what the step will
/// integrate). CITRA_STATUS_INVALID_ARGUMENT for an agent in another control
/// mode; on error `*out` is unchanged.
///
/// # Safety
/// `scene` is live; `out` writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_get_agent_action(scene: *const citra_scene, id: u64, out: *mut citra_agent_action) -> citra_status {
    boundary(|| {
        non_null(out, "out")?;
        let a = self::scene(scene)?.action(id)?;
        write_out(out, citra_agent_action { acceleration: a.acceleration, steering: a.steering }, "out")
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
