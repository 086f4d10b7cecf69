//! Fit-to-map views (issue 12 item 10): citra_map_fit_view gives the view
//! that shows a whole map (or a region) in a picture, and a top-down
//! picture drawn with it shows the road up to the margin and nothing in it.

use std::ffi::CString;
use std::ptr::{null, null_mut};
use std::sync::Arc;

use citra::capi::map::*;
use citra::capi::map_views::citra_map_fit_view;
use citra::capi::render::citra_view;
use citra::capi::status::citra_status;
use citra::geometry::{Aabb, Vec2};
use citra::map::LoadOptions;
use citra::render::fit::fit_view;
use citra::render::RasterSpec;
use citra::scene::{Scene, SceneConfig};

fn fixture(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/maps").join(name)
}

fn c_map(name: &str) -> *mut citra_map {
    let p = CString::new(fixture(name).to_str().unwrap()).unwrap();
    let mut m = null_mut();
    assert_eq!(unsafe { citra_map_load_sumo(p.as_ptr(), null(), &mut m) }, citra_status::Ok);
    m
}

const BLANK: citra_view = citra_view { center_x: -1.0, center_y: -1.0, meters_per_pixel: -1.0, width: 0, height: 0 };

#[test]
fn the_c_call_fits_the_whole_map_or_a_region() {
    let map = c_map("carla_Town01.net.xml");
    let mut b = citra_bounds { min_x: 0.0, min_y: 0.0, max_x: 0.0, max_y: 0.0 };
    let mut v = BLANK;
    unsafe {
        assert_eq!(citra_map_bounds(map, &mut b), citra_status::Ok);
        assert_eq!(citra_map_fit_view(map, null(), 800, 600, 10, &mut v), citra_status::Ok);
    }
    let whole = Aabb { min: Vec2::new(b.min_x, b.min_y), max: Vec2::new(b.max_x, b.max_y) };
    let want = fit_view(&whole, 800, 600, 10).unwrap();
    assert_eq!((v.center_x, v.center_y, v.meters_per_pixel, v.width, v.height), (want.center.x, want.center.y, want.meters_per_pixel, 800, 600));
    let region = citra_bounds { min_x: 100.0, min_y: -50.0, max_x: 200.0, max_y: 50.0 };
    unsafe { assert_eq!(citra_map_fit_view(map, &region, 400, 400, 0, &mut v), citra_status::Ok) };
    assert_eq!((v.center_x, v.center_y, v.meters_per_pixel), (150.0, 0.0, 0.25));
    // Errors leave *out unchanged.
    let mut untouched = BLANK;
    let bad = citra_bounds { min_x: f64::NAN, ..region };
    let point = citra_bounds { min_x: 1.0, min_y: 1.0, max_x: 1.0, max_y: 1.0 };
    unsafe {
        assert_eq!(citra_map_fit_view(map, &bad, 400, 400, 0, &mut untouched), citra_status::InvalidArgument);
        assert_eq!(citra_map_fit_view(map, &point, 400, 400, 0, &mut untouched), citra_status::InvalidArgument);
        assert_eq!(citra_map_fit_view(map, null(), 0, 400, 0, &mut untouched), citra_status::InvalidArgument);
        assert_eq!(citra_map_fit_view(map, null(), 400, 400, 200, &mut untouched), citra_status::InvalidArgument);
        assert_eq!(citra_map_fit_view(map, null(), 400, 400, 0, null_mut()), citra_status::NullPointer);
        assert_eq!(citra_map_fit_view(null(), null(), 400, 400, 0, &mut untouched), citra_status::NullPointer);
    }
    assert_eq!(untouched.width, 0);
    unsafe { citra_map_free(map) };
}

/// Drawn with the fitted view, the margin is background on every side and
/// road reaches it on the tighter side: the whole map is in the picture,
/// as large as it fits.
#[test]
fn a_picture_with_the_fitted_view_shows_the_whole_map() {
    let map = Arc::new(citra::map::sumo::load_file(&fixture("carla_Town01.net.xml"), &LoadOptions::default()).unwrap());
    let (w, h, margin) = (500u32, 300u32, 12u32);
    let view = fit_view(&map.bounds, w, h, margin).unwrap();
    let scene = Scene::without_model(map, RasterSpec::standard(), SceneConfig::default());
    let pm = scene.render_topdown(&view).unwrap();
    let background = |x: u32, y: u32| {
        let p = pm.pixel(x, y).unwrap().demultiply();
        (p.red(), p.green(), p.blue()) == (34, 40, 34)
    };
    // Anti-aliasing may tint the pixel next to the margin: allow one.
    let inner = margin - 1;
    let mut drawn = [false; 4]; // left, right, top, bottom columns/rows just inside the margin
    for y in 0..h {
        for x in 0..w {
            let in_margin = x < inner || y < inner || x >= w - inner || y >= h - inner;
            if in_margin {
                assert!(background(x, y), "pixel ({x}, {y}) in the margin is drawn");
            } else if !background(x, y) {
                drawn[0] |= x <= margin + 1;
                drawn[1] |= x >= w - margin - 2;
                drawn[2] |= y <= margin + 1;
                drawn[3] |= y >= h - margin - 2;
            }
        }
    }
    // Town01 is about square, the picture wide: the map fills the height.
    assert!(drawn[2] && drawn[3], "{drawn:?}");
    assert!(!drawn[0] && !drawn[1], "{drawn:?}");
}
