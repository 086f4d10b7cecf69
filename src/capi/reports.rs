//! Agent reports: state, conditions and infractions after the last step.

use super::agents::{citra_agent_state, citra_control_mode};
use super::ffi::{boundary, slice_mut, write_out};
use super::scene::{citra_scene, scene};
use super::status::{citra_status, CError};
use crate::scene::Agent;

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
    /// |speed - target| <= the target-speed tolerance at the last step.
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

fn report(a: &Agent) -> citra_agent_report {
    citra_agent_report {
        id: a.id,
        state: citra_agent_state { x: a.state.x, y: a.state.y, heading: a.state.heading, speed: a.state.speed },
        mode: citra_control_mode::from(a.mode) as u32,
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
