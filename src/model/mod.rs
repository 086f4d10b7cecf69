//! The learned model: an ONNX graph for one step of a batch of agents, run by
//! ONNX Runtime. [`spec`] holds the contract (names, shapes, metadata) that
//! the runtime checks before it accepts a model.

pub mod options;
mod pool;
pub mod runtime;
pub mod spec;

use std::borrow::Cow;

use ort::session::Session;
use ort::value::TensorRef;

use crate::error::{Error, ErrorKind, Result};
pub use options::{OptimizationLevel, SessionOptions};
pub use spec::ModelSpec;

/// The default model, embedded so that the library works with no model file.
pub static DEFAULT_MODEL: &[u8] = include_bytes!("../../onnx/models/default.onnx");

/// One step's inputs for a batch of `n` agents, flat and row-major.
pub struct StepInputs<'a> {
    pub n: usize,
    /// n x channels x height x width.
    pub birdview: &'a [f32],
    /// n x recurrent_size.
    pub recurrent_state: &'a [f32],
    /// n x latent_size, standard normal.
    pub latent_noise: &'a [f32],
    /// n, m/s.
    pub speed: &'a [f32],
    /// n, m/s (ignored where the mask is 0).
    pub target_speed: &'a [f32],
    /// n, 1 where the agent has a target speed.
    pub target_speed_mask: &'a [f32],
}

/// One step's outputs for the batch.
#[derive(Debug)]
pub struct StepOutputs {
    /// n x 2: acceleration (m/s^2), steering (radians).
    pub action: Vec<f32>,
    /// n x recurrent_size.
    pub next_recurrent_state: Vec<f32>,
}

/// A loaded, checked model. Shareable across threads and scenes (`Arc<Model>`).
///
/// An ONNX Runtime session (through ort) runs one call at a time, so the
/// model keeps a small pool of sessions of the same graph: a call takes an
/// idle one, and when every session is busy it opens another, up to
/// [`Model::max_sessions`] (the cores this process may run on); past that,
/// calls wait for one to come back. Calls on several threads at once
/// therefore run in parallel, and a single-threaded host opens one session
/// only. Every session computes the same outputs bit for bit (same graph,
/// same options), so which one serves a call never shows.
pub struct Model {
    pub spec: ModelSpec,
    /// The ONNX Runtime settings it was loaded with.
    pub options: SessionOptions,
    /// The graph, to open more sessions from (borrowed for the embedded model).
    bytes: Cow<'static, [u8]>,
    source: String,
    sessions: pool::Pool<Session>,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model").field("spec", &self.spec).finish()
    }
}

impl Model {
    /// Loads and checks a model from ONNX bytes with the default session
    /// options. `source` names it in messages.
    pub fn from_bytes(bytes: &[u8], source: &str) -> Result<Model> {
        Self::from_bytes_with(bytes, source, &SessionOptions::default())
    }

    /// Loads and checks a model from ONNX bytes with the given session options.
    pub fn from_bytes_with(bytes: &[u8], source: &str, options: &SessionOptions) -> Result<Model> {
        Self::load(Cow::Owned(bytes.to_vec()), source, options)
    }

    fn load(bytes: Cow<'static, [u8]>, source: &str, options: &SessionOptions) -> Result<Model> {
        options.check()?;
        if bytes.is_empty() {
            return Err(Error::new(ErrorKind::ModelFormat, format!("{source}: empty model file")));
        }
        let session = open_session(&bytes, source, options)?;
        let spec = spec::check_session(&session, source)?;
        let max_sessions = std::thread::available_parallelism().map_or(1, |n| n.get());
        Ok(Model { spec, options: *options, bytes, source: source.to_string(), sessions: pool::Pool::new(session, max_sessions) })
    }

    /// The most sessions this model opens (calls beyond that many at once wait).
    pub fn max_sessions(&self) -> usize {
        self.sessions.max()
    }

    /// How many sessions it has opened so far (1 until calls overlap).
    pub fn open_sessions(&self) -> usize {
        self.sessions.open()
    }

    /// Loads and checks a model file.
    pub fn from_file(path: &std::path::Path) -> Result<Model> {
        Self::from_file_with(path, &SessionOptions::default())
    }

    /// Loads and checks a model file with the given session options.
    pub fn from_file_with(path: &std::path::Path, options: &SessionOptions) -> Result<Model> {
        let bytes = crate::files::read_regular_file(path, crate::files::MAX_MODEL_FILE_BYTES, "model file")?;
        Self::load(Cow::Owned(bytes), &path.display().to_string(), options)
    }

    /// The embedded default model.
    pub fn default_model() -> Result<Model> {
        Self::default_model_with(&SessionOptions::default())
    }

    /// The embedded default model with the given session options.
    pub fn default_model_with(options: &SessionOptions) -> Result<Model> {
        Self::load(Cow::Borrowed(DEFAULT_MODEL), "embedded default model", options)
    }

    /// Runs one step for a batch. Fails without side effects; refuses NaN or
    /// infinite outputs.
    pub fn run(&self, x: &StepInputs) -> Result<StepOutputs> {
        let s = &self.spec;
        let (n, r, z) = (x.n, s.recurrent_size, s.latent_size);
        let px = s.raster.len();
        let sizes = [
            ("birdview", x.birdview.len(), n * px),
            ("recurrent_state", x.recurrent_state.len(), n * r),
            ("latent_noise", x.latent_noise.len(), n * z),
            ("speed", x.speed.len(), n),
            ("target_speed", x.target_speed.len(), n),
            ("target_speed_mask", x.target_speed_mask.len(), n),
        ];
        for (name, got, want) in sizes {
            if got != want {
                return Err(Error::invalid(format!("model input '{name}' has {got} values, expected {want}")));
            }
        }
        if n == 0 {
            return Ok(StepOutputs { action: Vec::new(), next_recurrent_state: Vec::new() });
        }
        let (c, h, w) = (s.raster.channels.len(), s.raster.height as usize, s.raster.width as usize);
        fn t(shape: Vec<usize>, data: &[f32]) -> Result<TensorRef<'_, f32>> {
            TensorRef::from_array_view((shape, data)).map_err(|e| Error::new(ErrorKind::Inference, format!("ONNX Runtime failed: {e}")))
        }
        let inputs = ort::inputs![
            "birdview" => t(vec![n, c, h, w], x.birdview)?,
            "recurrent_state" => t(vec![n, r], x.recurrent_state)?,
            "latent_noise" => t(vec![n, z], x.latent_noise)?,
            "speed" => t(vec![n, 1], x.speed)?,
            "target_speed" => t(vec![n, 1], x.target_speed)?,
            "target_speed_mask" => t(vec![n, 1], x.target_speed_mask)?,
        ];
        let mut session = self.sessions.take(|| {
            open_session(&self.bytes, &self.source, &self.options).map_err(|e| {
                Error::new(ErrorKind::Inference, format!("could not open another ONNX Runtime session for a concurrent call: {}", e.message))
            })
        })?;
        let result = Self::run_on(&mut session, inputs, n, r);
        self.sessions.give_back(session);
        result
    }

    fn run_on(session: &mut Session, inputs: Vec<(Cow<'_, str>, ort::session::SessionInputValue<'_>)>, n: usize, r: usize) -> Result<StepOutputs> {
        let infer = |e: ort::Error| Error::new(ErrorKind::Inference, format!("ONNX Runtime failed: {e}"));
        let outputs = session.run(inputs).map_err(infer)?;
        let take = |name: &str, want: usize| -> Result<Vec<f32>> {
            let v = outputs.get(name).ok_or_else(|| Error::new(ErrorKind::Inference, format!("model gave no output '{name}'")))?;
            let (_, data) = v.try_extract_tensor::<f32>().map_err(infer)?;
            if data.len() != want {
                return Err(Error::new(ErrorKind::Inference, format!("model output '{name}' has {} values, expected {want}", data.len())));
            }
            if let Some(i) = data.iter().position(|v| !v.is_finite()) {
                return Err(Error::new(
                    ErrorKind::NonFiniteOutput,
                    format!("model output '{name}' is not finite ({}) for batch row {}", data[i], i / (want / n)),
                ));
            }
            Ok(data.to_vec())
        };
        Ok(StepOutputs { action: take("action", n * 2)?, next_recurrent_state: take("next_recurrent_state", n * r)? })
    }
}

/// One ONNX Runtime session of the graph with the given settings.
fn open_session(bytes: &[u8], source: &str, options: &SessionOptions) -> Result<Session> {
    let env = runtime::environment()?;
    Session::builder(env)
        .and_then(|b| options.apply(b))
        .and_then(|mut b| b.commit_from_memory(bytes))
        .map_err(|e| Error::new(ErrorKind::ModelFormat, format!("{source}: not a usable ONNX model: {e}")))
}
