//! Reading input files without letting one exhaust memory: only regular
//! files (a path to /dev/zero, a FIFO or a directory is refused before any
//! byte is read) and at most a stated number of bytes.

use std::io::Read;
use std::path::Path;

use crate::error::{Error, ErrorKind, Result};

/// The largest map file the loaders read (1 GiB; a whole-city SUMO net is a
/// few hundred MB).
pub const MAX_MAP_FILE_BYTES: u64 = 1 << 30;
/// The largest model file read (1 GiB; the shipped models are ~1 MB).
pub const MAX_MODEL_FILE_BYTES: u64 = 1 << 30;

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
}
