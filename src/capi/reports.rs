//! Agent reports: state, conditions and infractions after the last step.

use super::agents::{citra_agent_state, citra_control_mode};
use super::ffi::{boundary, write_out};
use super::scene::{citra_scene, scene};
use super::sized::{sized_prefix, write_sized, write_sized_items};
use super::status::{citra_status, CError};
use crate::scene::Agent;

/// Everything about one agent after the last step. This struct grows when
/// the library learns new conditions or infraction kinds: set
/// `size = sizeof(citra_agent_report)` before citra_scene_get_agent (and
/// pass that size to citra_scene_get_agents); the library writes only the
/// fields that fit and sets `size` to the bytes written. The first layout
/// ended at `red_light_violations`; `collision_events` and `off_road_events`
/// came with step events (citra_scene_events).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_agent_report {
    /// Set by the caller to sizeof(citra_agent_report); the library sets it to the bytes written.
    pub size: usize,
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
    /// Collisions begun since it was added: one per other agent each time
    /// their boxes begin to overlap (its CITRA_EVENT_KIND_COLLISION events).
    pub collision_events: u64,
    /// Times it left the road since it was added (its CITRA_EVENT_KIND_OFF_ROAD events).
    pub off_road_events: u64,
}

/// The size of the first published layout (up to `red_light_violations`).
pub(crate) const REPORT_MIN_SIZE: usize = sized_prefix!(citra_agent_report, collision_events);

fn report(a: &Agent) -> citra_agent_report {
    citra_agent_report {
        size: 0,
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
        collision_events: a.totals.collision_events,
        off_road_events: a.totals.off_road_events,
    }
}

/// One agent's report. Set `out->size = sizeof *out` first; a size below
/// the first layout is CITRA_STATUS_INVALID_ARGUMENT. CITRA_STATUS_NOT_FOUND
/// for an id the scene does not hold (`*out` unchanged).
///
/// # Safety
/// `scene` is live; `out` points to a citra_agent_report (at least
/// `out->size` bytes) whose `size` is set.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_get_agent(scene: *const citra_scene, id: u64, out: *mut citra_agent_report) -> citra_status {
    boundary(|| {
        let s = self::scene(scene)?;
        let r = report(s.agent(id)?);
        write_sized(out, r, REPORT_MIN_SIZE, "out")
    })
}

/// Reports of all agents in ascending id order into `out`, an array of
/// `capacity` reports of `report_size` bytes each (pass
/// `sizeof(citra_agent_report)`; each report gets that many bytes, `size`
/// set); `*out_len` receives the number of agents. With too little room:
/// CITRA_STATUS_BUFFER_TOO_SMALL, `*out_len` set, `out` unchanged (call
/// with `out` NULL and capacity 0 to learn the number).
///
/// # Safety
/// `scene` is live; `out` holds `capacity` elements of `report_size`
/// writable bytes (NULL when capacity is 0); `out_len` writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_get_agents(scene: *const citra_scene, out: *mut citra_agent_report, report_size: usize, capacity: usize, out_len: *mut usize) -> citra_status {
    boundary(|| {
        let s = self::scene(scene)?;
        // The count goes out before the room is checked, as the array helper does.
        write_out(out_len, s.agent_count(), "out_len")?;
        let reports: Vec<citra_agent_report> = s.agents().map(report).collect();
        write_sized_items(&reports, out, report_size, REPORT_MIN_SIZE, capacity, out_len, "reports").map_err(|e| {
            if e.status == citra_status::BufferTooSmall {
                CError::new(citra_status::BufferTooSmall, format!("room for {capacity} reports, the scene has {} agents", reports.len()))
            } else {
                e
            }
        })
    })
}
