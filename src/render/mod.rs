//! Rasterisation: ego-centric, ego-rotated birdviews for the model, and
//! colour top-down views for people.
//!
//! Birdview pixel convention: the image is `width` x `height`, row 0 at the
//! top; the ego's box centre sits at pixel coordinate (`ego_col`, `ego_row`)
//! (a coordinate, not a pixel index: 32.0 is the edge between pixels 31 and
//! 32) and faces up; the agent's left is the image's left.

pub mod birdview;
pub mod coverage;
pub mod fit;
pub mod simd;
pub mod spec;
pub mod tiles;
pub mod topdown;

pub use birdview::{render_birdview, AgentShape, BirdviewInput, MAX_DRAWN_AGENTS};
pub use spec::{Channel, RasterSpec};
