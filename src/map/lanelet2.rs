//! Being written (placeholder until the loader lands).
use crate::error::{Error, Result};
use crate::map::{LoadOptions, Map};
pub fn load_file(path: &std::path::Path, _opts: &LoadOptions) -> Result<Map> {
    Err(Error::map_format(format!("{}: loader not written yet", path.display())))
}
pub fn parse_str(_text: &str, source: &str, _opts: &LoadOptions) -> Result<Map> {
    Err(Error::map_format(format!("{source}: loader not written yet")))
}
