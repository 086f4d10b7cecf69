//! The kinematic bicycle model that turns the model's actions into motion.
//! This is the one implementation; `onnx/citra_train/kinematics.py` mirrors it
//! in torch and `tests/golden/kinematics.json` keeps the two equal.
//!
//! State: box centre (x, y), heading psi (radians CCW from +x), speed v (m/s).
//! Action: acceleration alpha (m/s^2) and steering beta (radians), where beta
//! is the slip angle of the velocity at the box centre. `lr` is the distance
//! from the box centre to the rear axle.
//!
//! One step of length dt (semi-implicit: the new speed moves the car):
//!   v'   = max(v + alpha dt, 0)            (no reversing)
//!   x'   = x + v' cos(psi + beta) dt
//!   y'   = y + v' sin(psi + beta) dt
//!   psi' = psi + v' / lr * sin(beta) dt

use crate::geometry::wrap_angle;

/// An agent's kinematic state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub speed: f64,
}

/// Acceleration (m/s^2) and steering (slip angle, radians).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Action {
    pub acceleration: f64,
    pub steering: f64,
}

/// Physical limits the model was trained with (from its metadata).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Largest forward acceleration, m/s^2 (positive).
    pub max_acceleration: f64,
    /// Largest braking deceleration, m/s^2 (positive).
    pub max_deceleration: f64,
    /// Largest steering (slip) angle magnitude, radians.
    pub max_steering: f64,
    /// Largest speed, m/s.
    pub max_speed: f64,
}

impl Limits {
    /// The limits models are trained with by default
    /// (`onnx/citra_train/model.py`, `ModelConfig`); a scene without a model
    /// applies them to host-action agents.
    pub const DEFAULT: Limits = Limits { max_acceleration: 4.0, max_deceleration: 8.0, max_steering: 0.5, max_speed: 40.0 };

    /// Clamps an action into the limits.
    pub fn clamp(&self, a: Action) -> Action {
        Action {
            acceleration: a.acceleration.clamp(-self.max_deceleration, self.max_acceleration),
            steering: a.steering.clamp(-self.max_steering, self.max_steering),
        }
    }
}

/// Advances one step. `action` must already be within the limits.
pub fn step(s: State, a: Action, lr: f64, dt: f64, max_speed: f64) -> State {
    let v = (s.speed + a.acceleration * dt).clamp(0.0, max_speed);
    let dir = s.heading + a.steering;
    State {
        x: s.x + v * dir.cos() * dt,
        y: s.y + v * dir.sin() * dt,
        heading: wrap_angle(s.heading + v / lr * a.steering.sin() * dt),
        speed: v,
    }
}

/// The action that takes `s0` to `s1` in one step (the inverse of [`step`]
/// where speeds stay positive). Used to turn recorded tracks into actions.
pub fn inverse(s0: State, s1: State, lr: f64, dt: f64) -> Action {
    let acceleration = (s1.speed - s0.speed) / dt;
    let steering = if s1.speed > 1e-6 {
        let turn = wrap_angle(s1.heading - s0.heading);
        (turn * lr / (s1.speed * dt)).clamp(-1.0, 1.0).asin()
    } else {
        0.0
    };
    Action { acceleration, steering }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.1;

    #[test]
    fn straight_line_accelerates() {
        let s = State { x: 0.0, y: 0.0, heading: 0.0, speed: 10.0 };
        let n = step(s, Action { acceleration: 2.0, steering: 0.0 }, 1.5, DT, 50.0);
        assert!((n.speed - 10.2).abs() < 1e-12);
        assert!((n.x - 1.02).abs() < 1e-12);
        assert_eq!(n.y, 0.0);
        assert_eq!(n.heading, 0.0);
    }

    #[test]
    fn hand_computed_turn() {
        let s = State { x: 1.0, y: 2.0, heading: 0.5, speed: 5.0 };
        let n = step(s, Action { acceleration: -1.0, steering: 0.1 }, 2.0, DT, 50.0);
        let v = 4.9;
        assert!((n.speed - v).abs() < 1e-12);
        assert!((n.x - (1.0 + v * 0.6f64.cos() * DT)).abs() < 1e-12);
        assert!((n.y - (2.0 + v * 0.6f64.sin() * DT)).abs() < 1e-12);
        assert!((n.heading - (0.5 + v / 2.0 * 0.1f64.sin() * DT)).abs() < 1e-12);
    }

    #[test]
    fn never_reverses() {
        let s = State { x: 0.0, y: 0.0, heading: 1.0, speed: 0.3 };
        let n = step(s, Action { acceleration: -8.0, steering: 0.2 }, 1.5, DT, 50.0);
        assert_eq!(n.speed, 0.0);
        assert_eq!((n.x, n.y, n.heading), (0.0, 0.0, 1.0));
    }

    #[test]
    fn inverse_round_trips() {
        let lr = 1.7;
        for (i, (acc, steer)) in [(1.5, 0.05), (-3.0, -0.2), (0.0, 0.4), (2.5, -0.01)].iter().enumerate() {
            let s0 = State { x: 3.0 * i as f64, y: -2.0, heading: -2.9 + i as f64, speed: 8.0 };
            let a = Action { acceleration: *acc, steering: *steer };
            let s1 = step(s0, a, lr, DT, 50.0);
            let back = inverse(s0, s1, lr, DT);
            assert!((back.acceleration - acc).abs() < 1e-9, "{back:?}");
            assert!((back.steering - steer).abs() < 1e-9, "{back:?}");
        }
    }

    #[test]
    fn limits_clamp() {
        let l = Limits { max_acceleration: 4.0, max_deceleration: 8.0, max_steering: 0.5, max_speed: 40.0 };
        let a = l.clamp(Action { acceleration: -20.0, steering: 2.0 });
        assert_eq!(a, Action { acceleration: -8.0, steering: 0.5 });
    }
}
