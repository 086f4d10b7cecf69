//! Shared test scaffolding: a small junction map made in code, and the
//! fixture model.
#![allow(dead_code)]

use std::path::PathBuf;
use std::sync::Arc;

use citra::geometry::Vec2;
use citra::map::{BoundaryKind, LaneBoundary, LoadOptions, Map, MapParts, StopLine};
use citra::model::Model;

/// A zeroed C struct with its leading `size` set to the struct's size.
pub fn sized<T>() -> T {
    // SAFETY: the C API's sized structs are plain data whose first field is a usize.
    let mut v: T = unsafe { std::mem::zeroed() };
    unsafe { (&mut v as *mut T as *mut usize).write(std::mem::size_of::<T>()) };
    v
}

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<Vec2> {
    vec![Vec2::new(x0, y0), Vec2::new(x1, y0), Vec2::new(x1, y1), Vec2::new(x0, y1)]
}

/// Two 14 m wide roads crossing at the origin, 400 m long, with a centre
/// line and one stop line (light "west") for eastbound traffic at x = -8.
pub fn junction_parts() -> MapParts {
    MapParts {
        drivable: vec![rect(-200.0, -7.0, 200.0, 7.0), rect(-7.0, -200.0, 7.0, 200.0)],
        boundaries: vec![
            LaneBoundary { points: vec![Vec2::new(-200.0, 0.0), Vec2::new(-7.0, 0.0)], kind: BoundaryKind::Solid },
            LaneBoundary { points: vec![Vec2::new(7.0, 0.0), Vec2::new(200.0, 0.0)], kind: BoundaryKind::Dashed },
        ],
        light_ids: vec!["west".into()],
        stop_lines: vec![StopLine { a: Vec2::new(-8.0, -7.0), b: Vec2::new(-8.0, 0.0), direction: Vec2::new(1.0, 0.0), light: 0 }],
        programs: vec![],
        lanes: vec![],
        yield_lines: vec![],
    }
}

pub fn junction() -> Arc<Map> {
    Arc::new(Map::new(junction_parts(), "junction", &LoadOptions::default()).unwrap())
}

pub fn fixture_model() -> Arc<Model> {
    Arc::new(Model::from_file(&root().join("onnx/models/fixture.onnx")).unwrap())
}

pub fn bad_model_path(name: &str) -> PathBuf {
    root().join("tests/fixtures/models").join(name)
}

/// The library's last error message (the C API's), for assertion messages.
pub fn c_last_error() -> String {
    // SAFETY: the library returns a NUL-terminated string that lives until the next call.
    unsafe { std::ffi::CStr::from_ptr(citra::capi::status::citra_last_error_message()) }.to_string_lossy().into_owned()
}

/// The fixture model and the tiny JSON map, loaded through the C API (the
/// caller frees them with citra_model_free / citra_map_free).
pub fn c_fixture_model_and_map() -> (*mut citra::capi::model::citra_model, *mut citra::capi::map::citra_map) {
    use citra::capi::{map::*, model::*, status::citra_status};
    use std::ffi::CString;
    use std::ptr::{null, null_mut};
    let path = CString::new(root().join("onnx/models/fixture.onnx").to_string_lossy().into_owned()).unwrap();
    let mut model = null_mut();
    assert_eq!(unsafe { citra_model_load_file(path.as_ptr(), &mut model) }, citra_status::Ok, "{}", c_last_error());
    let json = CString::new(root().join("tests/fixtures/maps/tiny.json").to_string_lossy().into_owned()).unwrap();
    let mut map = null_mut();
    assert_eq!(unsafe { citra_map_load_json(json.as_ptr(), null(), &mut map) }, citra_status::Ok, "{}", c_last_error());
    (model, map)
}
