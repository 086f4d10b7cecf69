//! Helpers shared by the file loaders: reading a file, parsing XML, and
//! error messages that start with the source name.

use std::fmt::Display;
use std::path::Path;

use crate::error::{Error, Result};
use crate::geometry::Vec2;

/// Reads a map file as UTF-8, decompressing gzip data (found by its magic
/// bytes, so `x.net.xml.gz` and a gzipped file under any name both load).
/// Returns the text and the source name used in messages (the path as given).
pub(crate) fn read_map_file(path: &Path) -> Result<(String, String)> {
    let source = path.display().to_string();
    let (bytes, _) = crate::files::read_maybe_gzipped(path, crate::files::MAX_MAP_FILE_BYTES, crate::files::MAX_DECOMPRESSED_MAP_BYTES, "map file")?;
    let text = String::from_utf8(bytes)
        .map_err(|e| format_error(&source, format!("not UTF-8 text (invalid byte at offset {})", e.utf8_error().valid_up_to())))?;
    Ok((text, source))
}

/// A MapFormat error whose message begins with the source name.
pub(crate) fn format_error(source: &str, msg: impl Display) -> Error {
    Error::map_format(format!("{source}: {msg}"))
}

/// The deepest element nesting the XML loaders accept. SUMO nets and
/// Lanelet2 files nest 3-4 deep; a hostile file nested 30,000 deep used to
/// overflow the host's stack in the parser.
pub(crate) const MAX_XML_DEPTH: usize = 256;

/// Parses XML, reporting the position of a syntax error; refuses nesting
/// deeper than [`MAX_XML_DEPTH`] before the parser sees the text.
pub(crate) fn parse_xml<'a>(text: &'a str, source: &str) -> Result<roxmltree::Document<'a>> {
    check_xml_depth(text).map_err(|at| {
        format_error(source, format!("XML nested deeper than {MAX_XML_DEPTH} elements (at byte {at}); not a map file"))
    })?;
    roxmltree::Document::parse(text).map_err(|e| format_error(source, format!("malformed XML: {e}")))
}

/// An iterative scan of element nesting (start tags, end tags, empty-element
/// tags; comments, CDATA, processing instructions and declarations skipped,
/// quoted attribute values honoured). Err(byte offset) past the limit. Not a
/// validator: malformed input is left to the parser.
pub(crate) fn check_xml_depth(text: &str) -> std::result::Result<(), usize> {
    let b = text.as_bytes();
    let find = |from: usize, pat: &[u8]| -> usize {
        b.get(from..).and_then(|rest| rest.windows(pat.len()).position(|w| w == pat)).map_or(b.len(), |k| from + k + pat.len())
    };
    let (mut depth, mut i) = (0usize, 0usize);
    while i < b.len() {
        if b[i] != b'<' {
            i += 1;
            continue;
        }
        let rest = &b[i..];
        if rest.starts_with(b"<!--") {
            i = find(i + 4, b"-->");
        } else if rest.starts_with(b"<![CDATA[") {
            i = find(i + 9, b"]]>");
        } else if rest.starts_with(b"<?") {
            i = find(i + 2, b"?>");
        } else if rest.starts_with(b"<!") {
            i = find(i + 2, b">");
        } else if rest.starts_with(b"</") {
            depth = depth.saturating_sub(1);
            i = find(i + 2, b">");
        } else {
            let mut j = i + 1;
            let mut quote = None;
            while j < b.len() {
                let c = b[j];
                match quote {
                    Some(q) if c == q => quote = None,
                    Some(_) => {}
                    None if c == b'"' || c == b'\'' => quote = Some(c),
                    None if c == b'>' => break,
                    None => {}
                }
                j += 1;
            }
            if !(j < b.len() && b[j - 1] == b'/') {
                depth += 1;
                if depth > MAX_XML_DEPTH {
                    return Err(i);
                }
            }
            i = j + 1;
        }
    }
    Ok(())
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
        let cases: [(&str, Parse); 6] = [
            ("tiny.osm", lanelet2::parse_str),
            ("tiny_latlon.osm", lanelet2::parse_str),
            ("tiny.net.xml", sumo::parse_str),
            ("tiny.json", json::parse_str),
            ("lanes.osm", lanelet2::parse_str),
            ("lanes.json", json::parse_str),
        ];
        let replacements = ["", "9e307", "-", "\"", "<", ">", "0", ",", " ", "nan", "1e999", "-1"];
        let mut seed: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 33) as usize
        };
        for (name, parse) in cases {
            let text = std::fs::read_to_string(dir.join(name)).unwrap();
            for opts in [LoadOptions::default(), LoadOptions { left_handed: true, origin_lat: 49.0, origin_lon: 8.4, ..Default::default() }] {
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

    /// Gzipped fixtures load to the same maps as the plain ones, through
    /// every loader; gzip is found by its magic bytes, not the name; a
    /// truncated gzip is a format error naming the file.
    #[test]
    fn gzipped_maps_load_like_plain_ones() {
        use crate::map::load_util::test_support::fixture;
        type Load = fn(&std::path::Path, &LoadOptions) -> crate::error::Result<super::super::Map>;
        let cases: [(&str, Load); 3] = [("tiny.net.xml", sumo::load_file), ("tiny.osm", lanelet2::load_file), ("lanes.json", json::load_file)];
        let dir = std::env::temp_dir().join(format!("citra-gz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (name, load) in cases {
            let opts = LoadOptions::default();
            let plain = load(&fixture(name), &opts).unwrap();
            let gz = load(&fixture(&format!("{name}.gz")), &opts).unwrap_or_else(|e| panic!("{name}.gz: {}", e.message));
            assert_eq!(json::to_string(&plain), json::to_string(&gz), "{name}");
            assert_eq!(gz.source, fixture(&format!("{name}.gz")).display().to_string());
            // Gzip data under the plain name loads too.
            let renamed = dir.join(name);
            std::fs::copy(fixture(&format!("{name}.gz")), &renamed).unwrap();
            assert_eq!(json::to_string(&load(&renamed, &opts).unwrap()), json::to_string(&plain), "{name} renamed");
        }
        std::fs::remove_dir_all(&dir).unwrap();
        let e = sumo::load_file(&fixture("bad_truncated.net.xml.gz"), &LoadOptions::default()).unwrap_err();
        assert_eq!(e.kind, crate::error::ErrorKind::MapFormat);
        assert!(e.message.contains("bad_truncated.net.xml.gz: cannot decompress"), "{}", e.message);
    }

    /// 30,000 nested elements (a few hundred KB) used to overflow the stack;
    /// both XML loaders now refuse them with a MapFormat error, even on a
    /// thread with a small stack, and real nesting still parses.
    #[test]
    fn deep_xml_nesting_is_refused_without_recursion() {
        let deep = format!("<?xml version=\"1.0\"?><osm>{}{}</osm>", "<a x='>'>".repeat(30_000), "</a>".repeat(30_000));
        std::thread::Builder::new()
            .stack_size(256 * 1024)
            .spawn(move || {
                for (parse, name) in [(lanelet2::parse_str as fn(&str, &str, &LoadOptions) -> _, "deep.osm"), (sumo::parse_str, "deep.net.xml")] {
                    let e = parse(&deep, name, &LoadOptions::default()).unwrap_err();
                    assert_eq!(e.kind, crate::error::ErrorKind::MapFormat);
                    assert!(e.message.contains("nested deeper than"), "{}", e.message);
                }
            })
            .unwrap()
            .join()
            .unwrap();
        let ok = format!("<r>{}<!-- <x><x><x> --><![CDATA[<y><y>]]><e a=\"/>\"/>{}</r>", "<a>".repeat(250), "</a>".repeat(250));
        assert_eq!(super::check_xml_depth(&ok), Ok(()));
        let too_deep = format!("<r>{}{}</r>", "<a>".repeat(256), "</a>".repeat(256));
        assert!(super::check_xml_depth(&too_deep).is_err());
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
