//! Placeholder, being written.
#[derive(Debug, Default)]
pub struct TileCache;
