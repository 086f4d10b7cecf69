//! Reading input files without letting one exhaust memory: only regular
//! files (a path to /dev/zero, a FIFO or a directory is refused before any
//! byte is read) and at most a stated number of bytes. Gzipped inputs
//! (found by their magic bytes, whatever the name) are decompressed with
//! the same cap on what they decompress to, so a gzip bomb is refused
//! after at most that many bytes.

use std::io::Read;
use std::path::Path;

use crate::error::{Error, ErrorKind, Result};

/// The largest map file the loaders read (1 GiB; a whole-city SUMO net is a
/// few hundred MB).
pub const MAX_MAP_FILE_BYTES: u64 = 1 << 30;
/// The largest model file read (1 GiB; the shipped models are ~1 MB).
pub const MAX_MODEL_FILE_BYTES: u64 = 1 << 30;

/// The largest size a gzipped map file may decompress to: the plain-file
/// cap, so that compressing a map never changes whether it loads.
pub const MAX_DECOMPRESSED_MAP_BYTES: u64 = MAX_MAP_FILE_BYTES;

/// The two bytes every gzip member starts with (RFC 1952).
const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// Whether `bytes` start like gzip data.
pub fn is_gzip(bytes: &[u8]) -> bool {
    bytes.starts_with(&GZIP_MAGIC)
}

/// Reads a regular file of at most `cap` bytes and, when it is gzip data,
/// decompresses it to at most `decompressed_cap` bytes. Returns the
/// (decompressed) bytes and whether the file was gzipped.
pub fn read_maybe_gzipped(path: &Path, cap: u64, decompressed_cap: u64, what: &str) -> Result<(Vec<u8>, bool)> {
    let bytes = read_regular_file(path, cap, what)?;
    if !is_gzip(&bytes) {
        return Ok((bytes, false));
    }
    Ok((gunzip_capped(&bytes, decompressed_cap, &path.display().to_string(), what)?, true))
}

/// Decompresses gzip data (every member, as `gzip -d` does: a concatenated
/// file is several members) to at most `cap` bytes. Past the cap: an Io
/// error, with no more than `cap + 1` bytes held. Corrupt or truncated
/// data: a MapFormat error (the file's content is bad, not the reading).
pub fn gunzip_capped(bytes: &[u8], cap: u64, name: &str, what: &str) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    // take(cap + 1): one byte past the cap tells "too large" from "exactly cap".
    let decoder = flate2::read::MultiGzDecoder::new(bytes);
    decoder
        .take(cap.saturating_add(1))
        .read_to_end(&mut out)
        .map_err(|e| Error::new(ErrorKind::MapFormat, format!("{name}: cannot decompress the gzipped {what}: {e}")))?;
    if out.len() as u64 > cap {
        return Err(Error::new(
            ErrorKind::Io,
            format!("{name}: the gzipped {what} decompresses to more than the {cap} bytes this library reads (a gzip bomb?)"),
        ));
    }
    Ok(out)
}

/// Reads a whole regular file of at most `cap` bytes. `what` names the file
/// in messages ("map file", "model file").
pub fn read_regular_file(path: &Path, cap: u64, what: &str) -> Result<Vec<u8>> {
    let name = path.display();
    let io = |msg: String| Error::new(ErrorKind::Io, format!("{name}: {msg}"));
    let file = std::fs::File::open(path).map_err(|e| io(format!("cannot open the {what}: {e}")))?;
    let meta = file.metadata().map_err(|e| io(format!("cannot read the {what}'s metadata: {e}")))?;
    if !meta.is_file() {
        return Err(io(format!("the {what} is not a regular file (a device, FIFO or directory cannot be loaded)")));
    }
    if meta.len() > cap {
        return Err(io(format!("the {what} is {} bytes, more than the {cap} bytes this library reads", meta.len())));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    // take(cap + 1): a file that grows while being read is still bounded.
    file.take(cap + 1).read_to_end(&mut bytes).map_err(|e| io(format!("cannot read the {what}: {e}")))?;
    if bytes.len() as u64 > cap {
        return Err(io(format!("the {what} grew past {cap} bytes while being read")));
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_directories_and_large_files_are_refused_before_reading() {
        for p in ["/dev/zero", "/dev/urandom", "/tmp"] {
            let e = read_regular_file(Path::new(p), MAX_MAP_FILE_BYTES, "map file").unwrap_err();
            assert_eq!(e.kind, ErrorKind::Io);
            assert!(e.message.contains("not a regular file"), "{p}: {}", e.message);
        }
        let dir = std::env::temp_dir().join(format!("citra-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("big.xml");
        std::fs::write(&f, vec![b'x'; 100]).unwrap();
        let e = read_regular_file(&f, 99, "map file").unwrap_err();
        assert!(e.message.contains("100 bytes, more than the 99"), "{}", e.message);
        assert_eq!(read_regular_file(&f, 100, "map file").unwrap().len(), 100);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn gzip(data: &[u8]) -> Vec<u8> {
        use std::io::Write;
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        enc.write_all(data).unwrap();
        enc.finish().unwrap()
    }

    #[test]
    fn gzip_is_found_by_its_magic_bytes_and_every_member_is_read() {
        let text = b"<net>a map</net>".repeat(100);
        let gz = gzip(&text);
        assert!(is_gzip(&gz) && !is_gzip(&text) && !is_gzip(b"\x1f"));
        assert_eq!(gunzip_capped(&gz, 1 << 20, "m.gz", "map file").unwrap(), text);
        // Two members (`cat a.gz b.gz`) decompress to both parts.
        let two = [gzip(b"first "), gzip(b"second")].concat();
        assert_eq!(gunzip_capped(&two, 100, "m.gz", "map file").unwrap(), b"first second");
        // Exactly at the cap is fine, one byte over is not.
        assert_eq!(gunzip_capped(&gz, text.len() as u64, "m.gz", "map file").unwrap().len(), text.len());
        let e = gunzip_capped(&gz, text.len() as u64 - 1, "m.gz", "map file").unwrap_err();
        assert_eq!(e.kind, ErrorKind::Io);
    }

    /// A small bomb: 20 KB that would decompress to 20 MB, refused at a
    /// 1 MiB cap with a clear message, holding no more than the cap.
    #[test]
    fn a_gzip_bomb_is_refused_at_the_cap() {
        let bomb = gzip(&vec![0u8; 20 << 20]);
        assert!(bomb.len() < 30_000, "{}", bomb.len());
        let e = gunzip_capped(&bomb, 1 << 20, "bomb.osm.gz", "map file").unwrap_err();
        assert_eq!(e.kind, ErrorKind::Io);
        assert!(e.message.starts_with("bomb.osm.gz: ") && e.message.contains("decompresses to more than the 1048576 bytes"), "{}", e.message);
    }

    #[test]
    fn corrupt_and_truncated_gzip_are_format_errors() {
        let gz = gzip(&b"<osm></osm>".repeat(50));
        for bad in [&gz[..gz.len() / 2], &gz[..3]] {
            let e = gunzip_capped(bad, 1 << 20, "t.osm.gz", "map file").unwrap_err();
            assert_eq!(e.kind, ErrorKind::MapFormat, "{}", e.message);
            assert!(e.message.contains("cannot decompress the gzipped map file"), "{}", e.message);
        }
        let mut flipped = gz.clone();
        flipped[12] ^= 0xff;
        assert!(gunzip_capped(&flipped, 1 << 20, "t.osm.gz", "map file").is_err());
    }
}
