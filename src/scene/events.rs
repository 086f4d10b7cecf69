//! What happened at a step, so that a host learns it without polling every
//! agent: a collision begins, an agent leaves the road, runs a red light,
//! reaches a waypoint or its target speed. Infractions give an event at
//! their first step only (a collision per pair of agents), not again while
//! they last.

/// What happened to an agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum EventKind {
    /// Its box began to overlap agent `other`'s (each of the two gets one).
    Collision { other: u64 },
    /// Its box left the drivable area (by more than the off-road tolerance).
    OffRoad,
    /// It entered a stop line of light `light` (map order) while that light was red.
    RedLight { light: usize },
    /// It passed waypoint `index` of its list.
    WaypointReached { index: usize },
    /// Its speed came within the tolerance of its target speed.
    TargetSpeedReached,
}

impl EventKind {
    /// The kind's number (the C API's citra_event_kind), also its bit in an [`EventKinds`] mask.
    pub fn code(&self) -> u32 {
        match self {
            EventKind::Collision { .. } => 0,
            EventKind::OffRoad => 1,
            EventKind::RedLight { .. } => 2,
            EventKind::WaypointReached { .. } => 3,
            EventKind::TargetSpeedReached => 4,
        }
    }

    /// The other agent, the light or the waypoint the event names (0 when none).
    pub fn subject(&self) -> u64 {
        match *self {
            EventKind::Collision { other } => other,
            EventKind::RedLight { light } => light as u64,
            EventKind::WaypointReached { index } => index as u64,
            EventKind::OffRoad | EventKind::TargetSpeedReached => 0,
        }
    }
}

/// One thing that happened at a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Event {
    /// The scene's step count after that step (1 for the first step).
    pub step: u64,
    /// The agent it happened to.
    pub agent: u64,
    pub kind: EventKind,
}

impl Event {
    /// The order events are listed in: by agent id, then kind, then the subject.
    pub fn order_key(&self) -> (u64, u32, u64) {
        (self.agent, self.kind.code(), self.kind.subject())
    }
}

/// Which kinds of events a scene records: bit `k` for the kind whose
/// [`EventKind::code`] is `k`. [`EventKinds::ALL`] (the default) has every
/// bit set, kinds added in later versions included.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventKinds(pub u32);

impl EventKinds {
    pub const ALL: EventKinds = EventKinds(u32::MAX);
    pub const NONE: EventKinds = EventKinds(0);

    pub fn contains(&self, kind: &EventKind) -> bool {
        self.0 & (1 << kind.code()) != 0
    }
}

impl Default for EventKinds {
    fn default() -> Self {
        EventKinds::ALL
    }
}
