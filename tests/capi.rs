//! The C functions' error paths, called directly from Rust.

use std::ffi::{CStr, CString};
use std::ptr::{null, null_mut};

use citra::capi::map::*;
use citra::capi::model::*;
use citra::capi::render::*;
use citra::capi::runtime::*;
use citra::capi::{agents::*, conditions::*, lights::*, reports::*, scene::*};
use citra::capi::status::*;

fn last_error() -> String {
    unsafe { CStr::from_ptr(citra_last_error_message()) }.to_string_lossy().into_owned()
}

/// A zeroed C struct with its leading `size` set to the struct's size.
fn sized<T>() -> T {
    // SAFETY: the C API's sized structs are plain data whose first field is a usize.
    let mut v: T = unsafe { std::mem::zeroed() };
    unsafe { (&mut v as *mut T as *mut usize).write(std::mem::size_of::<T>()) };
    v
}

fn square_map() -> *mut citra_map {
    let pts = [citra_point { x: -100.0, y: -10.0 }, citra_point { x: 100.0, y: -10.0 }, citra_point { x: 100.0, y: 10.0 }, citra_point { x: -100.0, y: 10.0 }];
    let polys = [citra_polygon { points: pts.as_ptr(), len: 4 }];
    let id = CString::new("L1").unwrap();
    let stops = [citra_stop_line { a: citra_point { x: 0.0, y: -10.0 }, b: citra_point { x: 0.0, y: 0.0 }, direction: citra_point { x: 1.0, y: 0.0 }, light_id: id.as_ptr() }];
    let g = citra_map_geometry { size: std::mem::size_of::<citra_map_geometry>(), polygons: polys.as_ptr(), polygon_count: 1, triangles: null(), triangle_count: 0, boundaries: null(), boundary_count: 0, stop_lines: stops.as_ptr(), stop_line_count: 1, ..Default::default() };
    let mut map = null_mut();
    assert_eq!(unsafe { citra_map_from_geometry(&g, null(), &mut map) }, citra_status::Ok);
    map
}

fn fixture() -> *mut citra_model {
    let path = CString::new(concat!(env!("CARGO_MANIFEST_DIR"), "/onnx/models/fixture.onnx")).unwrap();
    let mut m = null_mut();
    assert_eq!(unsafe { citra_model_load_file(path.as_ptr(), &mut m) }, citra_status::Ok, "{}", last_error());
    m
}

fn state(x: f64) -> citra_agent_state {
    citra_agent_state { x, y: -5.0, heading: 0.0, speed: 5.0 }
}

#[test]
fn statuses_have_names_and_errors_have_messages() {
    for v in citra_status::ALL.iter().map(|s| *s as u32) {
        let s = unsafe { CStr::from_ptr(citra_status_str(v)) }.to_str().unwrap();
        assert!(!s.is_empty() && s != "unknown status", "{v}");
    }
    assert_eq!(unsafe { CStr::from_ptr(citra_status_str(999)) }.to_str().unwrap(), "unknown status");
    let mut m = null_mut();
    let bad = CString::new("/nonexistent.onnx").unwrap();
    assert_eq!(unsafe { citra_model_load_file(bad.as_ptr(), &mut m) }, citra_status::Io);
    assert!(m.is_null(), "out-param untouched on error");
    assert!(last_error().contains("/nonexistent.onnx"));
    // The buffer-copy form: too small reports the length.
    let mut len = 0usize;
    let mut tiny = [0 as std::ffi::c_char; 4];
    assert_eq!(unsafe { citra_last_error(tiny.as_mut_ptr(), tiny.len(), &mut len) }, citra_status::BufferTooSmall);
    assert_eq!(len, last_error().len());
    let mut big = vec![0 as std::ffi::c_char; len + 1];
    assert_eq!(unsafe { citra_last_error(big.as_mut_ptr(), big.len(), null_mut()) }, citra_status::Ok);
    assert_eq!(unsafe { CStr::from_ptr(big.as_ptr()) }.to_str().unwrap(), last_error());
    // NULL with a capacity is a NULL pointer; NULL with capacity 0 asks for the length.
    assert_eq!(unsafe { citra_last_error(null_mut(), 100, &mut len) }, citra_status::NullPointer);
    assert_eq!(unsafe { citra_last_error(null_mut(), 0, &mut len) }, citra_status::BufferTooSmall);
    assert_eq!(len, last_error().len());
}

#[test]
fn null_pointers_are_refused() {
    unsafe {
        assert_eq!(citra_model_load_default(null_mut()), citra_status::NullPointer);
        assert_eq!(citra_model_load_file(null(), null_mut()), citra_status::NullPointer);
        assert_eq!(citra_map_load_sumo(null(), null(), null_mut()), citra_status::NullPointer);
        assert_eq!(citra_map_from_geometry(null(), null(), null_mut()), citra_status::NullPointer);
        assert_eq!(citra_scene_new(null(), null(), null(), null_mut()), citra_status::NullPointer);
        assert_eq!(citra_scene_step(null_mut(), null_mut()), citra_status::NullPointer);
        assert_eq!(citra_scene_get_agents(null(), null_mut(), std::mem::size_of::<citra_agent_report>(), 0, null_mut()), citra_status::NullPointer);
        // _free(NULL) is a no-op.
        assert_eq!(citra_scene_free(null_mut()), citra_status::Ok);
        assert_eq!(citra_map_free(null_mut()), citra_status::Ok);
        assert_eq!(citra_model_free(null_mut()), citra_status::Ok);
    }
}

#[test]
fn scene_calls_check_everything() {
    let model = fixture();
    let map = square_map();
    let mut scene = null_mut();
    unsafe {
        assert_eq!(citra_scene_new(model, map, null(), &mut scene), citra_status::Ok);
        let mut id = 0u64;
        assert_eq!(citra_scene_add_agent(scene, null(), &state(-50.0), 0, &mut id), citra_status::Ok);
        assert_eq!(id, 1);
        // NaN, infinity, bad enum values, unknown ids.
        let mut other = 0u64;
        assert_eq!(citra_scene_add_agent(scene, null(), &citra_agent_state { x: f64::NAN, ..state(0.0) }, 0, &mut other), citra_status::InvalidArgument);
        assert!(last_error().contains("x must be a finite number"), "{}", last_error());
        assert_eq!(citra_scene_add_agent(scene, null(), &state(0.0), 7, &mut other), citra_status::InvalidArgument);
        assert_eq!(other, 0);
        assert_eq!(citra_scene_set_target_speed(scene, id, f64::INFINITY), citra_status::InvalidArgument);
        assert_eq!(citra_scene_set_target_speed(scene, 42, 3.0), citra_status::NotFound);
        assert!(last_error().contains("42"));
        assert_eq!(citra_scene_set_control_mode(scene, id, 5), citra_status::InvalidArgument);
        assert_eq!(citra_scene_remove_agent(scene, 42), citra_status::NotFound);
        let nowhere = CString::new("nowhere").unwrap();
        assert_eq!(citra_scene_set_light_state(scene, nowhere.as_ptr(), 1), citra_status::NotFound);
        let l1 = CString::new("L1").unwrap();
        assert_eq!(citra_scene_set_light_state(scene, l1.as_ptr(), 9), citra_status::InvalidArgument);
        assert_eq!(citra_scene_set_light_state(scene, l1.as_ptr(), 1), citra_status::Ok);
        let wps = [citra_point { x: 0.0, y: f64::NAN }];
        assert_eq!(citra_scene_set_waypoints(scene, id, wps.as_ptr(), 1), citra_status::InvalidArgument);
        assert_eq!(citra_scene_set_waypoints(scene, id, null(), 3), citra_status::NullPointer);
        assert_eq!(citra_scene_set_waypoints(scene, id, null(), 0), citra_status::Ok);
        // Buffers of the wrong size.
        let mut len = 0usize;
        assert_eq!(citra_scene_birdview_len(scene, &mut len), citra_status::Ok);
        let mut bv = vec![0.0f32; len];
        assert_eq!(citra_scene_render_birdview(scene, id, bv.as_mut_ptr(), len - 1), citra_status::BufferTooSmall);
        let mut two = vec![0.0f32; 2 * len];
        assert_eq!(citra_scene_render_birdview(scene, id, two.as_mut_ptr(), len + 1), citra_status::InvalidArgument);
        let ids2 = [id, id];
        assert_eq!(citra_scene_render_birdviews(scene, ids2.as_ptr(), 2, two.as_mut_ptr(), 2 * len - 1), citra_status::BufferTooSmall);
        assert_eq!(citra_scene_render_birdviews(scene, ids2.as_ptr(), 2, two.as_mut_ptr(), 2 * len), citra_status::Ok);
        assert_eq!(citra_scene_render_birdview(scene, id, bv.as_mut_ptr(), len), citra_status::Ok);
        assert!(bv.iter().any(|v| *v > 0.0));
        let mut info = sized::<citra_model_info>();
        assert_eq!(citra_model_get_info(model, &mut info), citra_status::Ok);
        let mut h = vec![0.0f32; info.recurrent_size + 1];
        assert_eq!(citra_scene_get_recurrent_state(scene, id, h.as_mut_ptr(), h.len()), citra_status::InvalidArgument);
        assert_eq!(citra_scene_get_recurrent_state(scene, id, h.as_mut_ptr(), info.recurrent_size), citra_status::Ok);
        // Reports: too small a buffer reports the count and writes nothing.
        let mut reports = vec![sized::<citra_agent_report>(); 1];
        let mut n = 0usize;
        assert_eq!(citra_scene_get_agents(scene, reports.as_mut_ptr(), std::mem::size_of::<citra_agent_report>(), 0, &mut n), citra_status::BufferTooSmall);
        assert_eq!(n, 1);
        let mut timings = sized::<citra_step_timings>();
        assert_eq!(citra_scene_step(scene, &mut timings), citra_status::Ok);
        assert!(timings.model > 0.0);
        assert_eq!(citra_scene_get_agents(scene, reports.as_mut_ptr(), std::mem::size_of::<citra_agent_report>(), 1, &mut n), citra_status::Ok);
        assert_eq!(reports[0].id, id);
        assert!(reports[0].state.x > -50.0);
        // Pictures.
        let view = citra_view { center_x: 0.0, center_y: 0.0, meters_per_pixel: 0.5, width: 64, height: 32 };
        let mut rgba = vec![0u8; 64 * 4 * 32];
        assert_eq!(citra_scene_render_topdown(scene, &view, rgba.as_mut_ptr(), 64 * 4 - 1), citra_status::InvalidArgument);
        assert_eq!(citra_scene_render_topdown(scene, &view, rgba.as_mut_ptr(), 64 * 4), citra_status::Ok);
        assert!(rgba.chunks(4).all(|p| p[3] == 255));
        let bad_view = citra_view { meters_per_pixel: f64::NAN, ..view };
        assert_eq!(citra_scene_render_topdown(scene, &bad_view, rgba.as_mut_ptr(), 64 * 4), citra_status::InvalidArgument);
        // Strings into small buffers.
        let mut buf = [0 as std::ffi::c_char; 3];
        let mut need = 0usize;
        assert_eq!(citra_model_variant(model, buf.as_mut_ptr(), buf.len(), &mut need), citra_status::BufferTooSmall);
        assert_eq!(need, "fixture".len());
        // Handles freed: the scene keeps map and model alive; a second free is caught.
        assert_eq!(citra_model_free(model), citra_status::Ok);
        assert_eq!(citra_map_free(map), citra_status::Ok);
        assert_eq!(citra_scene_step(scene, null_mut()), citra_status::Ok);
        assert_eq!(citra_map_free(map), citra_status::InvalidHandle);
        assert_eq!(citra_scene_free(scene), citra_status::Ok);
        assert_eq!(citra_scene_step(scene, null_mut()), citra_status::InvalidHandle);
        assert_eq!(citra_scene_free(scene), citra_status::InvalidHandle);
        // A handle of the wrong type is not live either.
        assert_eq!(citra_map_free(model as *mut citra_map), citra_status::InvalidHandle);
    }
}

#[test]
fn geometry_errors_name_the_element() {
    let pts = [citra_point { x: 0.0, y: 0.0 }, citra_point { x: 1.0, y: 0.0 }];
    let polys = [citra_polygon { points: pts.as_ptr(), len: 2 }];
    let g = citra_map_geometry { size: std::mem::size_of::<citra_map_geometry>(), polygons: polys.as_ptr(), polygon_count: 1, triangles: null(), triangle_count: 0, boundaries: null(), boundary_count: 0, stop_lines: null(), stop_line_count: 0, ..Default::default() };
    let mut map = null_mut();
    assert_eq!(unsafe { citra_map_from_geometry(&g, null(), &mut map) }, citra_status::InvalidArgument);
    assert!(last_error().contains("polygon 0"));
    let tri = [citra_point { x: 0.0, y: 0.0 }, citra_point { x: f64::NAN, y: 0.0 }, citra_point { x: 0.0, y: 1.0 }];
    let g = citra_map_geometry { size: std::mem::size_of::<citra_map_geometry>(), polygons: null(), polygon_count: 0, triangles: tri.as_ptr(), triangle_count: 1, ..g };
    assert_eq!(unsafe { citra_map_from_geometry(&g, null(), &mut map) }, citra_status::MapFormat);
    assert!(map.is_null());
    let g = citra_map_geometry { triangle_count: 0, triangles: null(), ..g };
    assert_eq!(unsafe { citra_map_from_geometry(&g, null(), &mut map) }, citra_status::MapFormat);
    assert!(last_error().contains("no drivable area"));
    let opts = citra_map_options { size: std::mem::size_of::<citra_map_options>(), left_handed: false, origin_lat: f64::NAN, origin_lon: 0.0, junctions_from_lanes: false };
    assert_eq!(unsafe { citra_map_from_geometry(&g, &opts, &mut map) }, citra_status::InvalidArgument);
}

#[test]
fn render_only_scenes_parse_their_channels() {
    let map = square_map();
    let mut scene = null_mut();
    let ch = CString::new("drivable_area, ego,waypoint").unwrap();
    let spec = citra_raster_spec { size: std::mem::size_of::<citra_raster_spec>(), width: 32, height: 32, meters_per_pixel: 0.5, ego_col: 16.0, ego_row: 16.0, channels: ch.as_ptr() };
    unsafe {
        assert_eq!(citra_scene_new_render_only(map, &spec, null(), &mut scene), citra_status::Ok);
        let mut len = 0;
        assert_eq!(citra_scene_birdview_len(scene, &mut len), citra_status::Ok);
        assert_eq!(len, 3 * 32 * 32);
        let mut id = 0;
        assert_eq!(citra_scene_add_agent(scene, null(), &state(0.0), 0, &mut id), citra_status::Ok);
        assert_eq!(citra_scene_step(scene, null_mut()), citra_status::NoModel);
        let ids = [id, id];
        let mut out = vec![0.0f32; 2 * len];
        assert_eq!(citra_scene_render_birdviews(scene, ids.as_ptr(), 2, out.as_mut_ptr(), out.len()), citra_status::Ok);
        assert_eq!(&out[..len], &out[len..]);
        let bad = CString::new("ego,sonar").unwrap();
        let spec2 = citra_raster_spec { channels: bad.as_ptr(), ..spec };
        let mut s2 = null_mut();
        assert_eq!(citra_scene_new_render_only(map, &spec2, null(), &mut s2), citra_status::InvalidArgument);
        assert!(last_error().contains("sonar"));
        citra_scene_free(scene);
        citra_map_free(map);
    }
    assert!(!citra_version().is_null());
}

#[test]
fn a_stale_handle_never_aliases_a_new_one() {
    // Free a scene, make a new one (the allocator reuses the memory), use
    // the old handle: it must be refused every time, and the new scene must
    // not be touched (issue: 19 of 20 tries used to act on the new scene).
    unsafe {
        let model = fixture();
        let map = square_map();
        for _ in 0..20 {
            let mut old = null_mut();
            assert_eq!(citra_scene_new(model, map, null(), &mut old), citra_status::Ok);
            assert_eq!(citra_scene_free(old), citra_status::Ok);
            let mut new = null_mut();
            assert_eq!(citra_scene_new(model, map, null(), &mut new), citra_status::Ok);
            assert_ne!(old, new);
            let mut id = 0u64;
            let cfg = citra_agent_config { size: std::mem::size_of::<citra_agent_config>(), length: 4.5, width: 2.0, rear_axle_offset: 1.4 };
            let st = state(0.0);
            assert_eq!(citra_scene_add_agent(old, &cfg, &st, 0, &mut id), citra_status::InvalidHandle);
            assert_eq!(citra_scene_step(old, null_mut()), citra_status::InvalidHandle);
            assert_eq!(citra_scene_free(old), citra_status::InvalidHandle);
            let mut reports = [sized::<citra_agent_report>(); 1];
            let mut n = 7usize;
            assert_eq!(citra_scene_get_agents(new, reports.as_mut_ptr(), std::mem::size_of::<citra_agent_report>(), 1, &mut n), citra_status::Ok);
            assert_eq!(n, 0, "the stale handle acted on the new scene");
            assert_eq!(citra_scene_free(new), citra_status::Ok);
        }
        // Handles are tokens, never addresses: a value that is not one is refused.
        assert_eq!(citra_scene_step(std::ptr::dangling_mut(), null_mut()), citra_status::InvalidHandle);
        assert_eq!(citra_model_free(model), citra_status::Ok);
        assert_eq!(citra_map_free(map), citra_status::Ok);
    }
}
