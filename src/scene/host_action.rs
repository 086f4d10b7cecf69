//! Host-action agents ([`ControlMode::HostAction`]): the host gives the
//! action (acceleration, steering) and the step integrates it with the same
//! kinematics and the same clamps as the model's actions, so a player's car
//! or an RL policy drives through the scene's physics.
//!
//! The action is held: every step applies the last one set, until the host
//! sets another; an agent that enters the mode starts with the zero action
//! (keep speed, steer straight). Host-action agents move in the same step as
//! the model-driven ones, from the same instant: the model's agents see
//! them where they were before the step, as they see each other.

use super::{ControlMode, Scene};
use crate::error::{check_finite, Error, Result};
use crate::kinematics::{self, Action, Limits};

impl Scene {
    /// The kinematic limits the step applies: the model's, or
    /// [`Limits::DEFAULT`] for a scene without a model.
    pub fn limits(&self) -> Limits {
        self.model.as_ref().map_or(Limits::DEFAULT, |m| m.spec.limits)
    }

    /// Sets the action of host-action agent `id` for the next steps
    /// (acceleration m/s^2, steering = slip angle at the box centre, radians;
    /// see [`crate::kinematics`]). Finite values only; values beyond the
    /// limits are clamped by the step, as the model's are.
    pub fn set_action(&mut self, id: u64, action: Action) -> Result<()> {
        check_action(id, &action)?;
        let a = self.agent_mut(id)?;
        check_mode(a.id, a.mode)?;
        a.host_action = action;
        Ok(())
    }

    /// Sets the actions of many host-action agents (`ids[k]` gets
    /// `actions[k]`); checks them all first, so an error changes nothing.
    pub fn set_actions(&mut self, ids: &[u64], actions: &[Action]) -> Result<()> {
        if ids.len() != actions.len() {
            return Err(Error::invalid(format!("{} ids but {} actions", ids.len(), actions.len())));
        }
        for (id, act) in ids.iter().zip(actions) {
            check_action(*id, act)?;
            check_mode(*id, self.agent(*id)?.mode)?;
        }
        for (id, act) in ids.iter().zip(actions) {
            self.agent_mut(*id)?.host_action = *act;
        }
        Ok(())
    }

    /// The action the next step applies to host-action agent `id`: the one
    /// set, clamped into [`Scene::limits`].
    pub fn action(&self, id: u64) -> Result<Action> {
        let a = self.agent(id)?;
        check_mode(a.id, a.mode)?;
        Ok(self.limits().clamp(a.host_action))
    }

    /// Moves every host-action agent by its clamped action (part of the step).
    pub(super) fn move_host_action_agents(&mut self) {
        let limits = self.limits();
        let dt = self.rules.dt;
        for a in self.agents.values_mut().filter(|a| a.mode == ControlMode::HostAction) {
            let act = limits.clamp(a.host_action);
            a.state = kinematics::step(a.state, act, a.config.rear_axle_offset, dt, limits.max_speed);
        }
    }
}

fn check_action(id: u64, a: &Action) -> Result<()> {
    check_finite(&format!("agent {id}: acceleration"), a.acceleration)?;
    check_finite(&format!("agent {id}: steering"), a.steering)?;
    Ok(())
}

fn check_mode(id: u64, mode: ControlMode) -> Result<()> {
    if mode != ControlMode::HostAction {
        return Err(Error::invalid(format!(
            "agent {id} is {} (control mode {mode:?}), not host-action: set its control mode to HostAction first",
            if mode == ControlMode::Model { "model-driven" } else { "host-driven" }
        )));
    }
    Ok(())
}
