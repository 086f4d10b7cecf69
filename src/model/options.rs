//! ONNX Runtime session options a host may choose when it loads a model.
//! The defaults are what the library always used: one intra-op thread (on
//! 2 shared cores ONNX Runtime's default pool, one thread per core, was 2x
//! slower: its threads spin while they wait), sequential execution, and
//! every graph optimisation.

use crate::error::{Error, Result};

/// How much ONNX Runtime rewrites the graph before running it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OptimizationLevel {
    /// No rewrites (for debugging a model).
    Disable,
    /// Constant folding and redundant-node removal.
    Basic,
    /// Basic plus node fusions.
    Extended,
    /// Everything, layout changes included (ONNX Runtime's default).
    #[default]
    All,
}

/// The session settings of one model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionOptions {
    /// Threads that split the work inside one operator. 0: ONNX Runtime's
    /// choice (one per core).
    pub intra_op_threads: u32,
    /// Threads that run independent operators at once; used only with
    /// `parallel_execution`. 0: ONNX Runtime's choice.
    pub inter_op_threads: u32,
    /// Run independent branches of the graph in parallel (the shipped
    /// models are one chain: it rarely helps).
    pub parallel_execution: bool,
    pub optimization_level: OptimizationLevel,
    /// Let idle pool threads spin before they sleep: lower latency when
    /// the cores are free, wasted CPU when the host needs them. Matters
    /// only with more than one thread.
    pub allow_spinning: bool,
}

impl Default for SessionOptions {
    fn default() -> Self {
        SessionOptions { intra_op_threads: 1, inter_op_threads: 1, parallel_execution: false, optimization_level: OptimizationLevel::All, allow_spinning: true }
    }
}

/// More threads than this is a mistake (a garbage value), not a request.
pub const MAX_THREADS: u32 = 1024;

impl SessionOptions {
    /// Refuses thread counts over [`MAX_THREADS`].
    pub fn check(&self) -> Result<()> {
        for (name, n) in [("intra_op_threads", self.intra_op_threads), ("inter_op_threads", self.inter_op_threads)] {
            if n > MAX_THREADS {
                return Err(Error::invalid(format!("{name} is {n}, more than {MAX_THREADS}")));
            }
        }
        Ok(())
    }

    /// The builder with these settings applied.
    pub(crate) fn apply(&self, b: ort::session::builder::SessionBuilder) -> ort::Result<ort::session::builder::SessionBuilder> {
        use ort::session::builder::GraphOptimizationLevel as L;
        let level = match self.optimization_level {
            OptimizationLevel::Disable => L::Disable,
            OptimizationLevel::Basic => L::Level1,
            OptimizationLevel::Extended => L::Level2,
            OptimizationLevel::All => L::All,
        };
        let b = b.with_intra_threads(self.intra_op_threads as usize)?;
        let b = b.with_inter_threads(self.inter_op_threads as usize)?;
        let b = b.with_parallel_execution(self.parallel_execution)?;
        let b = b.with_optimization_level(level)?;
        let b = b.with_intra_op_spinning(self.allow_spinning)?;
        b.with_inter_op_spinning(self.allow_spinning).map_err(Into::into)
    }
}
