//! control-itra: an embeddable, controllable multi-agent driving model.
//!
//! Data flow, one module each: `map` (road geometry in) -> `scene` (agents,
//! controls, lights) -> `render` (ego-centric birdviews) -> `model` (ONNX
//! Runtime) -> `kinematics` (bicycle model) -> `scene` (conditions,
//! infractions) -> out through `capi` (the C ABI).

pub mod error;
pub mod files;
pub mod geometry;
pub mod kinematics;
pub mod map;
pub mod model;
pub mod render;
pub mod scene;

pub mod capi;
