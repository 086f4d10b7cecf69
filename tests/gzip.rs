//! Gzipped maps through the C API (issue 12 item 8): a real net gzipped at
//! test time loads to the same map as the plain file, and a gzip bomb at
//! the library's real cap is refused with CITRA_STATUS_IO and a message,
//! never by running out of memory.

use std::ffi::{CStr, CString};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::ptr::null_mut;

use citra::capi::lanes::citra_map_lane_count;
use citra::capi::map::*;
use citra::capi::status::*;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("citra-gzip-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn gzip_member(data: &[u8], level: u32) -> Vec<u8> {
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::new(level));
    enc.write_all(data).unwrap();
    enc.finish().unwrap()
}

fn load_sumo(path: &Path) -> (citra_status, *mut citra_map) {
    let p = CString::new(path.to_str().unwrap()).unwrap();
    let mut m = null_mut();
    let st = unsafe { citra_map_load_sumo(p.as_ptr(), std::ptr::null(), &mut m) };
    (st, m)
}

fn last_error() -> String {
    unsafe { CStr::from_ptr(citra_last_error_message()) }.to_string_lossy().into_owned()
}

fn saved_json(map: *mut citra_map, dir: &Path, name: &str) -> String {
    let out = dir.join(name);
    let p = CString::new(out.to_str().unwrap()).unwrap();
    assert_eq!(unsafe { citra_map_save_json(map, p.as_ptr()) }, citra_status::Ok);
    std::fs::read_to_string(out).unwrap()
}

#[test]
fn a_gzipped_carla_net_loads_like_the_plain_one() {
    let dir = temp_dir("net");
    let plain = root().join("tests/fixtures/maps/carla_Town01.net.xml");
    let gz = dir.join("carla_Town01.net.xml.gz");
    std::fs::write(&gz, gzip_member(&std::fs::read(&plain).unwrap(), 6)).unwrap();
    let (st, a) = load_sumo(&plain);
    assert_eq!(st, citra_status::Ok);
    let (st, b) = load_sumo(&gz);
    assert_eq!(st, citra_status::Ok, "{}", last_error());
    let (mut na, mut nb) = (0usize, 0usize);
    unsafe {
        assert_eq!(citra_map_lane_count(a, &mut na), citra_status::Ok);
        assert_eq!(citra_map_lane_count(b, &mut nb), citra_status::Ok);
    }
    assert!(na > 100 && na == nb, "{na} {nb}");
    assert_eq!(saved_json(a, &dir, "a.json"), saved_json(b, &dir, "b.json"));
    unsafe {
        citra_map_free(a);
        citra_map_free(b);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// About 1 MB of gzip (members of 64 MiB of zeros each, concatenated)
/// that decompresses to 1 GiB + 64 MiB: past the 1 GiB cap. Refused with
/// CITRA_STATUS_IO naming the file; the decoder stops one byte past the cap.
#[test]
fn a_gzip_bomb_past_the_cap_is_refused() {
    let dir = temp_dir("bomb");
    let member = gzip_member(&vec![0u8; 64 << 20], 9);
    let members = (citra::files::MAX_DECOMPRESSED_MAP_BYTES >> 26) as usize + 1;
    let bomb: Vec<u8> = member.iter().copied().cycle().take(member.len() * members).collect();
    assert!(bomb.len() < 2 << 20, "{} bytes", bomb.len());
    let path = dir.join("bomb.net.xml.gz");
    std::fs::write(&path, &bomb).unwrap();
    let (st, m) = load_sumo(&path);
    assert_eq!(st, citra_status::Io);
    assert!(m.is_null());
    let msg = last_error();
    assert!(msg.contains("bomb.net.xml.gz") && msg.contains("decompresses to more than the 1073741824 bytes"), "{msg}");
    std::fs::remove_dir_all(&dir).unwrap();
}
