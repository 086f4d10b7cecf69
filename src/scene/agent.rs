//! One agent: its body, state, controls and what happened to it.

use crate::geometry::{OrientedBox, Vec2};
use crate::kinematics::{Action, State};

/// Who moves an agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlMode {
    /// The model drives it.
    Model,
    /// The host sets its state each step; the model's agents still see it.
    Host,
    /// The host sets its action (acceleration, steering) and the step moves
    /// it with the scene's kinematics and limits, as it moves model-driven
    /// agents (a player's car, an RL policy); the model's agents see it.
    HostAction,
}

/// The body of an agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentConfig {
    /// Box length, metres.
    pub length: f64,
    /// Box width, metres.
    pub width: f64,
    /// Distance from the box centre back to the rear axle, metres (> 0).
    pub rear_axle_offset: f64,
}

impl Default for AgentConfig {
    /// A mid-size car.
    fn default() -> Self {
        AgentConfig { length: 4.5, width: 1.9, rear_axle_offset: 1.4 }
    }
}

/// Infractions found at the last step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Infractions {
    /// The box overlaps another agent's box.
    pub collision: bool,
    /// The lowest id among the agents it overlaps.
    pub collided_with: Option<u64>,
    /// The box lies outside the drivable area beyond the tolerance.
    pub off_road: bool,
    /// The box entered a stop line while its light was red.
    pub red_light: bool,
}

/// Infraction counts since the agent was added: steps with each infraction,
/// and how many times each began (the events).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct InfractionTotals {
    pub collision_steps: u64,
    pub off_road_steps: u64,
    pub red_light_violations: u64,
    /// Collisions begun: one per other agent per stretch of overlapping steps.
    pub collision_events: u64,
    /// Times the agent left the road (stretches of off-road steps).
    pub off_road_events: u64,
}

/// An agent of a scene.
#[derive(Debug, Clone)]
pub struct Agent {
    pub id: u64,
    pub config: AgentConfig,
    pub state: State,
    pub mode: ControlMode,
    /// The full ordered waypoint list; `waypoint_index` is the current one.
    pub waypoints: Vec<Vec2>,
    pub waypoint_index: usize,
    pub target_speed: Option<f64>,
    /// |v - target| <= the target-speed tolerance at the last step.
    pub target_speed_reached: bool,
    /// The target has been reached at some step since it was set.
    pub target_speed_ever_reached: bool,
    /// The action the next step applies to a [`ControlMode::HostAction`]
    /// agent, as the host gave it (the step clamps it into the limits); held
    /// until the host sets another, zero when the agent enters the mode.
    pub host_action: Action,
    /// The model's recurrent state h (zeros at spawn).
    pub recurrent: Vec<f32>,
    pub infractions: Infractions,
    pub totals: InfractionTotals,
    /// Stop lines the box overlapped at the last step (for "entered while red").
    pub(crate) on_stop_lines: Vec<usize>,
    /// Ids of the agents its box overlapped at the last step, ascending (for
    /// "a collision begins").
    pub(crate) overlapping: Vec<u64>,
}

impl Agent {
    pub fn shape(&self) -> OrientedBox {
        OrientedBox {
            center: Vec2::new(self.state.x, self.state.y),
            heading: self.state.heading,
            length: self.config.length,
            width: self.config.width,
        }
    }

    /// The waypoint shown to the model now, if any is left.
    pub fn current_waypoint(&self) -> Option<Vec2> {
        self.waypoints.get(self.waypoint_index).copied()
    }
}
