//! Step events: what happened at the last step (collisions begun, agents
//! leaving the road, red lights run, waypoints and target speeds reached),
//! read once per step instead of polling every agent's report.

use super::ffi::boundary;
use super::scene::{citra_scene, scene};
use super::sized::write_sized_items;
use super::status::citra_status;
use crate::scene::{Event, EventKind};

/// Kinds of step events (values of citra_event.kind; bit `1u << kind` of
/// citra_scene_config.event_mask). Later versions may add kinds: a host
/// skips events of kinds it does not know.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum citra_event_kind {
    /// The agent's box began to overlap another agent's (`other_agent`):
    /// one event for each of the two, at the first step of the overlap only.
    Collision = 0,
    /// The agent's box left the drivable area by more than 0.5 m, at the
    /// first step off road only.
    OffRoad = 1,
    /// The agent entered a stop line of light `index` (map order,
    /// citra_map_light_id) while the light was red, heading through it.
    /// Stop lines lying on one another count once, under the lowest light
    /// index: a SUMO lane has a light per outgoing link, all with the same
    /// stop line at the lane's end, and entering it on red is one event.
    RedLight = 2,
    /// The agent passed waypoint `index` of its list (several in one step
    /// when they lie within the waypoint radius together).
    WaypointReached = 3,
    /// The agent's speed came within the tolerance of its target speed
    /// (again after it had left the tolerance, or after a new target).
    TargetSpeedReached = 4,
}

c_enum!(citra_event_kind {
    Collision => "collision",
    OffRoad => "off road",
    RedLight => "red light",
    WaypointReached => "waypoint reached",
    TargetSpeedReached => "target speed reached",
});

/// One thing that happened to an agent at a step. This struct may grow in
/// later versions: citra_scene_events takes the caller's sizeof and writes
/// that much of each event.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_event {
    /// Set by the library to the bytes it wrote (the caller's sizeof, or less from an older library).
    pub size: usize,
    /// The scene's step count after the step it happened at (1 for the first step; citra_scene_counts).
    pub step: u64,
    /// The agent it happened to.
    pub agent: u64,
    /// A citra_event_kind value.
    pub kind: u32,
    /// CITRA_EVENT_KIND_COLLISION: the other agent's id; 0 for other kinds.
    pub other_agent: u64,
    /// CITRA_EVENT_KIND_RED_LIGHT: the light's index (map order);
    /// CITRA_EVENT_KIND_WAYPOINT_REACHED: the waypoint's index in the
    /// agent's list; 0 for other kinds.
    pub index: usize,
}

fn to_c(e: &Event) -> citra_event {
    let (kind, other_agent, index) = match e.kind {
        EventKind::Collision { other } => (citra_event_kind::Collision, other, 0),
        EventKind::OffRoad => (citra_event_kind::OffRoad, 0, 0),
        EventKind::RedLight { light } => (citra_event_kind::RedLight, 0, light),
        EventKind::WaypointReached { index } => (citra_event_kind::WaypointReached, 0, index),
        EventKind::TargetSpeedReached => (citra_event_kind::TargetSpeedReached, 0, 0),
    };
    debug_assert_eq!(kind as u32, e.kind.code());
    citra_event { size: 0, step: e.step, agent: e.agent, kind: kind as u32, other_agent, index }
}

/// The events of the scene's last successful citra_scene_step (none
/// before the first step; a failed step keeps the previous ones), in
/// ascending agent id, then kind, then `other_agent` / `index` order. Each
/// step replaces them, so read them after every step you care about; the
/// call itself changes nothing and may be repeated. Agents removed since
/// the step keep their events until the next one. Infractions give an
/// event at their first step only: a collision per pair of agents when
/// their boxes begin to overlap (not again until they have been apart for
/// a step), off road when the box leaves the road, a red light each time a
/// stop line is entered on red; the report's `collision`, `off_road` and
/// `red_light` flags say what holds at the last step.
///
/// Pass `event_size = sizeof(citra_event)`: the library writes that many
/// bytes of each event (an older host's shorter struct gets the fields it
/// knows), `event_size` bytes apart; a size below the first layout is
/// CITRA_STATUS_INVALID_ARGUMENT. `*out_len` gets the number of events; with
/// `capacity` below it, CITRA_STATUS_BUFFER_TOO_SMALL and `out` unchanged
/// (call with `out` NULL and capacity 0 to learn the number). Only the kinds
/// in the scene's citra_scene_config.event_mask are recorded.
///
/// # Safety
/// `scene` is live; `out` holds `capacity` elements of `event_size` writable
/// bytes (NULL when capacity is 0); `out_len` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_events(scene_ptr: *const citra_scene, out: *mut citra_event, event_size: usize, capacity: usize, out_len: *mut usize) -> citra_status {
    boundary(|| {
        let s = scene(scene_ptr)?;
        let events: Vec<citra_event> = s.events().iter().map(to_c).collect();
        write_sized_items(&events, out, event_size, std::mem::size_of::<citra_event>(), capacity, out_len, "events")
    })
}
