//! The model contract. A model is one ONNX graph for one step of a batch:
//!
//! | input               | shape          | meaning                                  |
//! |---------------------|----------------|------------------------------------------|
//! | `birdview`          | [N, C, H, W]   | rendered birdviews, values in [0, 1]     |
//! | `recurrent_state`   | [N, R]         | h_{t-1} (zeros at spawn)                 |
//! | `latent_noise`      | [N, Z]         | z_t ~ N(0, I), drawn by the runtime      |
//! | `speed`             | [N, 1]         | ego speed, m/s                           |
//! | `target_speed`      | [N, 1]         | target speed, m/s (any value if masked)  |
//! | `target_speed_mask` | [N, 1]         | 1 with a target speed, 0 without         |
//!
//! | output                 | shape  | meaning                                    |
//! |------------------------|--------|--------------------------------------------|
//! | `action`               | [N, 2] | acceleration m/s^2, steering (slip) radians |
//! | `next_recurrent_state` | [N, R] | h_t                                        |
//!
//! All float32; N is dynamic. Metadata key `citra.spec` holds a JSON object
//! (see [`SpecJson`]) with the raster, dt, the waypoint radius, kinematic
//! limits and provenance. A scene steps at the model's dt and applies its
//! waypoint radius (and target-speed tolerance, when the metadata has one):
//! [`StepRules`], checked against [`StepRules::BOUNDS`].

use ort::session::Session;
use ort::value::{TensorElementType, ValueType};
use serde::{Deserialize, Serialize};

use crate::error::{Error, ErrorKind, Result};
use crate::kinematics::Limits;
use crate::render::RasterSpec;

/// The default step, seconds (10 Hz): scenes without a model step at it,
/// and every shipped model declares it.
pub const DT: f64 = 0.1;
/// The default waypoint radius, metres: waypoints count as reached within
/// it and are drawn that size.
pub const WAYPOINT_RADIUS: f64 = 2.0;
/// The default target-speed tolerance: a target speed counts as reached
/// within this many m/s.
pub const TARGET_SPEED_TOLERANCE: f64 = 1.0;

/// The step length and the condition rules a scene applies: its model's
/// (from the metadata) or, without a model, the defaults above.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRules {
    /// Seconds per step.
    pub dt: f64,
    /// Metres: a waypoint this close to the box centre is passed; drawn this size.
    pub waypoint_radius: f64,
    /// m/s: a target speed this close counts as reached.
    pub target_speed_tolerance: f64,
}

impl StepRules {
    /// The contract's defaults.
    pub const DEFAULT: StepRules = StepRules { dt: DT, waypoint_radius: WAYPOINT_RADIUS, target_speed_tolerance: TARGET_SPEED_TOLERANCE };

    /// The closed ranges a model's metadata may set each within (name, min,
    /// max, unit): from 100 Hz to 1 Hz, waypoints from 10 cm to 20 m wide, a
    /// tolerance from 1 cm/s to 10 m/s. Outside them a model is refused
    /// (CITRA_STATUS_MODEL_MISMATCH naming the field).
    pub const BOUNDS: [(&'static str, f64, f64, &'static str); 3] =
        [("dt", 0.01, 1.0, "s"), ("waypoint_radius", 0.1, 20.0, "m"), ("target_speed_tolerance", 0.01, 10.0, "m/s")];

    /// The rules of a metadata object, checked against [`StepRules::BOUNDS`].
    fn from_spec(j: &SpecJson, source: &str) -> Result<StepRules> {
        let tolerance = j.target_speed_tolerance.unwrap_or(TARGET_SPEED_TOLERANCE);
        for ((name, lo, hi, unit), v) in Self::BOUNDS.iter().zip([j.dt, j.waypoint_radius, tolerance]) {
            if !(v.is_finite() && *lo <= v && v <= *hi) {
                return Err(mismatch(source, format!("metadata field '{name}' is {v} {unit}, the runtime accepts {lo} to {hi} {unit}")));
            }
        }
        Ok(StepRules { dt: j.dt, waypoint_radius: j.waypoint_radius, target_speed_tolerance: tolerance })
    }
}

impl Default for StepRules {
    fn default() -> Self {
        Self::DEFAULT
    }
}
/// The metadata key that carries [`SpecJson`].
pub const METADATA_KEY: &str = "citra.spec";
pub const FORMAT: &str = "citra-model";
pub const FORMAT_VERSION: u32 = 1;

pub const INPUTS: [&str; 6] = ["birdview", "recurrent_state", "latent_noise", "speed", "target_speed", "target_speed_mask"];
pub const OUTPUTS: [&str; 2] = ["action", "next_recurrent_state"];

/// The JSON in the model's metadata, as the training pipeline writes it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SpecJson {
    pub format: String,
    pub version: u32,
    pub raster: RasterJson,
    /// Seconds per step (see [`StepRules::BOUNDS`]).
    pub dt: f64,
    /// Metres (see [`StepRules::BOUNDS`]).
    pub waypoint_radius: f64,
    /// m/s; optional (absent: [`TARGET_SPEED_TOLERANCE`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_speed_tolerance: Option<f64>,
    pub kinematics: KinematicsJson,
    pub recurrent_size: usize,
    pub latent_size: usize,
    /// "itra", "control-itra-last-timestep", "control-itra", "fixture", ...
    pub variant: String,
    /// Which dataset version trained it.
    pub training_data: String,
    /// The source commit of the training code.
    pub source_commit: String,
    /// How the model was trained (optimiser steps, segments seen, recipe,
    /// dataset manifest hash, phases). Informational: read by people and
    /// tools, never by the runtime, so it is kept as free-form JSON.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub training: Option<serde_json::Value>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RasterJson {
    pub width: u32,
    pub height: u32,
    pub meters_per_pixel: f64,
    pub ego_col: f64,
    pub ego_row: f64,
    pub channels: Vec<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct KinematicsJson {
    pub max_acceleration: f64,
    pub max_deceleration: f64,
    pub max_steering: f64,
    pub max_speed: f64,
}

/// The checked contract of a loaded model.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSpec {
    pub raster: RasterSpec,
    /// dt, waypoint radius and target-speed tolerance: what its scenes apply.
    pub rules: StepRules,
    pub limits: Limits,
    pub recurrent_size: usize,
    pub latent_size: usize,
    pub variant: String,
    pub training_data: String,
    pub source_commit: String,
}

fn mismatch(source: &str, msg: String) -> Error {
    Error::new(ErrorKind::ModelMismatch, format!("{source}: {msg}"))
}

impl ModelSpec {
    /// Checks the metadata JSON field by field.
    pub fn from_json(text: &str, source: &str) -> Result<ModelSpec> {
        let j: SpecJson = serde_json::from_str(text)
            .map_err(|e| mismatch(source, format!("metadata '{METADATA_KEY}' is not a valid model spec: {e}")))?;
        if j.format != FORMAT {
            return Err(mismatch(source, format!("metadata field 'format' is '{}', expected '{FORMAT}'", j.format)));
        }
        if j.version != FORMAT_VERSION {
            return Err(mismatch(source, format!("metadata field 'version' is {}, this runtime reads version {FORMAT_VERSION}", j.version)));
        }
        let rules = StepRules::from_spec(&j, source)?;
        let r = &j.raster;
        let raster = RasterSpec::new(r.width, r.height, r.meters_per_pixel, r.ego_col, r.ego_row, &r.channels)
            .map_err(|e| mismatch(source, format!("metadata field 'raster': {}", e.message)))?;
        let k = &j.kinematics;
        for (name, v, hi) in [
            ("max_acceleration", k.max_acceleration, 50.0),
            ("max_deceleration", k.max_deceleration, 50.0),
            ("max_steering", k.max_steering, std::f64::consts::FRAC_PI_2),
            ("max_speed", k.max_speed, 150.0),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= hi) {
                return Err(mismatch(source, format!("metadata field 'kinematics.{name}' is {v}, expected in (0, {hi}]")));
            }
        }
        for (name, v) in [("variant", &j.variant), ("training_data", &j.training_data), ("source_commit", &j.source_commit)] {
            // C hosts read these as NUL-terminated strings: an embedded NUL
            // would make the reported length and the C string disagree.
            if v.contains('\0') {
                return Err(mismatch(source, format!("metadata field '{name}' contains a NUL character")));
            }
        }
        if !(1..=4096).contains(&j.recurrent_size) {
            return Err(mismatch(source, format!("metadata field 'recurrent_size' is {}, expected 1..=4096", j.recurrent_size)));
        }
        if !(1..=1024).contains(&j.latent_size) {
            return Err(mismatch(source, format!("metadata field 'latent_size' is {}, expected 1..=1024", j.latent_size)));
        }
        Ok(ModelSpec {
            raster,
            rules,
            limits: Limits {
                max_acceleration: k.max_acceleration,
                max_deceleration: k.max_deceleration,
                max_steering: k.max_steering,
                max_speed: k.max_speed,
            },
            recurrent_size: j.recurrent_size,
            latent_size: j.latent_size,
            variant: j.variant,
            training_data: j.training_data,
            source_commit: j.source_commit,
        })
    }

    /// The shape every input and output must have (-1 = the batch).
    pub fn expected_shape(&self, name: &str) -> Vec<i64> {
        let r = &self.raster;
        match name {
            "birdview" => vec![-1, r.channels.len() as i64, r.height as i64, r.width as i64],
            "recurrent_state" | "next_recurrent_state" => vec![-1, self.recurrent_size as i64],
            "latent_noise" => vec![-1, self.latent_size as i64],
            "action" => vec![-1, 2],
            _ => vec![-1, 1],
        }
    }
}

/// The runtime's contract and condition rules as one JSON object: the one
/// source the training and evaluation pipelines read (through
/// `citra_contract_json`) instead of keeping their own copies. Every value
/// here is what the runtime applies; a model must match the raster it
/// declares. dt, waypoint_radius and target_speed_tolerance are the
/// defaults (scenes without a model apply them); a model's metadata sets its
/// own within `model_step_rule_bounds`.
pub fn contract_json() -> String {
    let r = RasterSpec::standard();
    let names: Vec<&str> = r.channels.iter().map(|c| c.name()).collect();
    let known: Vec<&str> = crate::render::Channel::KNOWN.iter().map(|c| c.name()).collect();
    let shapes = |names: &[&str]| -> Vec<serde_json::Value> {
        names
            .iter()
            .map(|n| {
                let shape = match *n {
                    "birdview" => serde_json::json!(["N", "C", "H", "W"]),
                    "recurrent_state" | "next_recurrent_state" => serde_json::json!(["N", "R"]),
                    "latent_noise" => serde_json::json!(["N", "Z"]),
                    "action" => serde_json::json!(["N", 2]),
                    _ => serde_json::json!(["N", 1]),
                };
                serde_json::json!({"name": n, "shape": shape, "dtype": "float32"})
            })
            .collect()
    };
    let bounds: serde_json::Map<String, serde_json::Value> =
        StepRules::BOUNDS.iter().map(|(name, lo, hi, _)| (name.to_string(), serde_json::json!([lo, hi]))).collect();
    serde_json::json!({
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "metadata_key": METADATA_KEY,
        "dt": DT,
        "waypoint_radius": WAYPOINT_RADIUS,
        "target_speed_tolerance": TARGET_SPEED_TOLERANCE,
        "model_step_rule_bounds": bounds,
        "condition_rules": {
            "step": "a scene with a model steps by the model's dt and applies its waypoint_radius and target_speed_tolerance (metadata 'dt', 'waypoint_radius', optional 'target_speed_tolerance', each within model_step_rule_bounds); a scene without a model applies the defaults above",
            "waypoints": "after each step every waypoint within waypoint_radius of the box centre is passed, several in one step if they lie close; the next one is drawn; none after the last",
            "target_speed": "fed with mask 1 until the host clears it; reached within target_speed_tolerance (flags only, it keeps holding)"
        },
        "standard_raster": {
            "width": r.width, "height": r.height, "meters_per_pixel": r.meters_per_pixel,
            "ego_col": r.ego_col, "ego_row": r.ego_row, "channels": names,
        },
        "channels": known,
        "max_coordinate": crate::scene::MAX_COORDINATE,
        "inputs": shapes(&INPUTS),
        "outputs": shapes(&OUTPUTS),
    })
    .to_string()
}

/// Reads the metadata and checks every input and output of a session.
pub fn check_session(session: &Session, source: &str) -> Result<ModelSpec> {
    let meta = session
        .metadata()
        .map_err(|e| Error::new(ErrorKind::ModelFormat, format!("{source}: cannot read metadata: {e}")))?;
    let text = meta
        .custom(METADATA_KEY)
        .ok_or_else(|| mismatch(source, format!("no metadata '{METADATA_KEY}': not a control-itra model")))?;
    let spec = ModelSpec::from_json(&text, source)?;
    check_outlets(source, "input", &INPUTS, session.inputs().iter().map(|o| (o.name(), o.dtype())), &spec)?;
    check_outlets(source, "output", &OUTPUTS, session.outputs().iter().map(|o| (o.name(), o.dtype())), &spec)?;
    Ok(spec)
}

fn check_outlets<'a>(
    source: &str,
    what: &str,
    expected: &[&str],
    got: impl Iterator<Item = (&'a str, &'a ValueType)>,
    spec: &ModelSpec,
) -> Result<()> {
    let got: Vec<(&str, &ValueType)> = got.collect();
    for name in expected {
        let Some((_, ty)) = got.iter().find(|(n, _)| n == name) else {
            let names: Vec<&str> = got.iter().map(|g| g.0).collect();
            return Err(mismatch(source, format!("model has no {what} '{name}' (it has: {})", names.join(", "))));
        };
        let ValueType::Tensor { ty, shape, .. } = ty else {
            return Err(mismatch(source, format!("{what} '{name}' is not a tensor")));
        };
        if *ty != TensorElementType::Float32 {
            return Err(mismatch(source, format!("{what} '{name}' has element type {ty:?}, expected float32")));
        }
        let want = spec.expected_shape(name);
        let dims: Vec<i64> = shape.iter().copied().collect();
        let fits = dims.len() == want.len() && dims.iter().zip(&want).enumerate().all(|(i, (d, w))| if i == 0 { *d < 0 || *d >= 1 } else { d == w || *d < 0 });
        if !fits {
            return Err(mismatch(source, format!("{what} '{name}' has shape {dims:?}, expected {want:?} (-1 = batch)")));
        }
        if dims[0] > 0 {
            return Err(mismatch(source, format!("{what} '{name}' has a fixed batch size {}; the batch dimension must be dynamic", dims[0])));
        }
    }
    if let Some((extra, _)) = got.iter().find(|(n, _)| !expected.contains(n)) {
        return Err(mismatch(source, format!("model has an unexpected {what} '{extra}'")));
    }
    Ok(())
}
