//! Helpers shared by the file loaders: reading a file, parsing XML, and
//! error messages that start with the source name.

use std::fmt::Display;
use std::path::Path;

use crate::error::{Error, ErrorKind, Result};
use crate::geometry::Vec2;

/// Reads a map file as UTF-8. Returns the text and the source name used in
/// messages (the path as given).
pub(crate) fn read_map_file(path: &Path) -> Result<(String, String)> {
    let source = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| Error::new(ErrorKind::Io, format!("{source}: cannot read the file: {e}")))?;
    let text = String::from_utf8(bytes)
        .map_err(|e| format_error(&source, format!("not UTF-8 text (invalid byte at offset {})", e.utf8_error().valid_up_to())))?;
    Ok((text, source))
}

/// A MapFormat error whose message begins with the source name.
pub(crate) fn format_error(source: &str, msg: impl Display) -> Error {
    Error::map_format(format!("{source}: {msg}"))
}

/// Parses XML, reporting the position of a syntax error.
pub(crate) fn parse_xml<'a>(text: &'a str, source: &str) -> Result<roxmltree::Document<'a>> {
    roxmltree::Document::parse(text).map_err(|e| format_error(source, format!("malformed XML: {e}")))
}

/// Parses a finite number; `what` names the element and attribute.
pub(crate) fn parse_f64(source: &str, what: impl Display, value: &str) -> Result<f64> {
    match value.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format_error(source, format!("{what} is '{value}', not a finite number"))),
    }
}

/// A required attribute.
pub(crate) fn required_attr<'a>(node: roxmltree::Node<'a, '_>, name: &str, source: &str, what: impl Display) -> Result<&'a str> {
    node.attribute(name).ok_or_else(|| format_error(source, format!("{what} has no '{name}' attribute")))
}

/// The points of a polyline written "x,y x,y ..." (SUMO shapes); a third
/// coordinate (elevation) is ignored.
pub(crate) fn parse_shape(source: &str, what: impl Display, value: &str) -> Result<Vec<Vec2>> {
    let mut points = Vec::new();
    for pair in value.split_whitespace() {
        let mut coords = pair.split(',');
        let (Some(x), Some(y)) = (coords.next(), coords.next()) else {
            return Err(format_error(source, format!("{what}: shape point '{pair}' is not 'x,y'")));
        };
        let x = parse_f64(source, format_args!("{what}: shape x"), x)?;
        let y = parse_f64(source, format_args!("{what}: shape y"), y)?;
        points.push(Vec2::new(x, y));
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::super::{json, lanelet2, sumo, LoadOptions};

    /// A cheap stand-in for the fuzzer: truncations and byte edits of every
    /// fixture must give Ok or Err, never a panic.
    #[test]
    fn loaders_never_panic_on_damaged_fixtures() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/maps");
        type Parse = fn(&str, &str, &LoadOptions) -> crate::error::Result<super::super::Map>;
        let cases: [(&str, Parse); 4] = [
            ("tiny.osm", lanelet2::parse_str),
            ("tiny_latlon.osm", lanelet2::parse_str),
            ("tiny.net.xml", sumo::parse_str),
            ("tiny.json", json::parse_str),
        ];
        let replacements = ["", "9e307", "-", "\"", "<", ">", "0", ",", " ", "nan", "1e999", "-1"];
        let mut seed: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 33) as usize
        };
        for (name, parse) in cases {
            let text = std::fs::read_to_string(dir.join(name)).unwrap();
            for opts in [LoadOptions::default(), LoadOptions { left_handed: true, origin_lat: 49.0, origin_lon: 8.4 }] {
                for cut in (0..text.len()).step_by(61) {
                    if text.is_char_boundary(cut) {
                        let _ = parse(&text[..cut], name, &opts);
                    }
                }
                for _ in 0..300 {
                    let at = next() % text.len();
                    let len = next() % 8;
                    let (Some(head), Some(tail)) = (text.get(..at), text.get((at + len).min(text.len())..)) else { continue };
                    let damaged = format!("{head}{}{tail}", replacements[next() % replacements.len()]);
                    let _ = parse(&damaged, name, &opts);
                }
            }
        }
    }
}

/// Test helpers shared by the loaders' unit tests.
#[cfg(test)]
pub(crate) mod test_support {
    use std::path::{Path, PathBuf};

    use crate::error::{ErrorKind, Result};
    use crate::map::{LoadOptions, Map};

    /// A file in tests/fixtures/maps.
    pub(crate) fn fixture(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/maps").join(name)
    }

    /// Loads a malformed fixture with `load`, checks the error is MapFormat
    /// and names the file, and returns its message.
    pub(crate) fn format_error_of(load: fn(&Path, &LoadOptions) -> Result<Map>, name: &str) -> String {
        let e = load(&fixture(name), &LoadOptions::default()).expect_err(name);
        assert_eq!(e.kind, ErrorKind::MapFormat, "{name}: {}", e.message);
        assert!(e.message.contains(name), "{}", e.message);
        e.message
    }
}
