//! Model loading: the contract is checked and every mismatch is named.

mod common;

use citra::error::ErrorKind;
use citra::model::{Model, StepInputs};

fn load(name: &str) -> citra::error::Error {
    Model::from_file(&common::bad_model_path(name)).unwrap_err()
}

#[test]
fn fixture_and_default_load() {
    let m = common::fixture_model();
    assert_eq!(m.spec.raster, citra::render::RasterSpec::standard());
    assert_eq!(m.spec.recurrent_size, 32);
    // The shipped model sees the standard raster and, beyond it, the lanes running against the ego.
    let d = Model::default_model().unwrap();
    let standard = citra::render::RasterSpec::standard();
    let mut names = standard.channel_names();
    names.push("oncoming_lanes".into());
    let expected = citra::render::RasterSpec::new(standard.width, standard.height, standard.meters_per_pixel, standard.ego_col, standard.ego_row, &names).unwrap();
    assert_eq!(d.spec.raster, expected);
}

#[test]
fn wrong_dt_is_named() {
    let e = load("bad_dt.onnx");
    assert_eq!(e.kind, ErrorKind::ModelMismatch);
    assert!(e.message.contains("'dt' is 2.5 s, the runtime accepts 0.01 to 1 s"), "{}", e.message);
}

#[test]
fn missing_input_is_named() {
    let e = load("missing_input.onnx");
    assert_eq!(e.kind, ErrorKind::ModelMismatch);
    assert!(e.message.contains("no input 'target_speed_mask'"), "{}", e.message);
}

#[test]
fn fixed_batch_is_refused() {
    let e = load("fixed_batch.onnx");
    assert_eq!(e.kind, ErrorKind::ModelMismatch);
    assert!(e.message.contains("batch"), "{}", e.message);
}

#[test]
fn garbage_and_truncated_files_are_refused() {
    let e = Model::from_bytes(b"definitely not onnx", "garbage").unwrap_err();
    assert_eq!(e.kind, ErrorKind::ModelFormat, "{}", e.message);
    let bytes = std::fs::read(common::root().join("onnx/models/fixture.onnx")).unwrap();
    let e = Model::from_bytes(&bytes[..bytes.len() / 2], "truncated").unwrap_err();
    assert_eq!(e.kind, ErrorKind::ModelFormat, "{}", e.message);
    let e = Model::from_bytes(&[], "empty").unwrap_err();
    assert_eq!(e.kind, ErrorKind::ModelFormat);
    let e = Model::from_file(std::path::Path::new("/nonexistent/model.onnx")).unwrap_err();
    assert_eq!(e.kind, ErrorKind::Io);
    assert!(e.message.contains("/nonexistent/model.onnx"));
    // A device is refused before a byte is read (it used to be read until memory ran out).
    let e = Model::from_file(std::path::Path::new("/dev/zero")).unwrap_err();
    assert_eq!(e.kind, ErrorKind::Io);
    assert!(e.message.contains("not a regular file"), "{}", e.message);
}

#[test]
fn metadata_fields_are_checked_one_by_one() {
    let good = r#"{"format":"citra-model","version":1,"raster":{"width":64,"height":64,"meters_per_pixel":0.6,"ego_col":32,"ego_row":44,"channels":["ego"]},"dt":0.1,"waypoint_radius":2.0,"kinematics":{"max_acceleration":4,"max_deceleration":8,"max_steering":0.5,"max_speed":40},"recurrent_size":8,"latent_size":2,"variant":"x","training_data":"d","source_commit":"c"}"#;
    citra::model::ModelSpec::from_json(good, "m").unwrap();
    for (from, to, field) in [
        ("\"version\":1", "\"version\":2", "'version'"),
        ("\"waypoint_radius\":2.0", "\"waypoint_radius\":30.0", "'waypoint_radius' is 30 m"),
        ("[\"ego\"]", "[\"ego\",\"radar\"]", "unknown raster channel 'radar'"),
        ("\"max_steering\":0.5", "\"max_steering\":-1", "'kinematics.max_steering'"),
        ("\"recurrent_size\":8", "\"recurrent_size\":0", "'recurrent_size'"),
        ("\"width\":64", "\"width\":0", "'raster'"),
        ("\"variant\":\"x\",", "\"variant\":\"x\",\"extra\":1,", "unknown field"),
        ("\"variant\":\"x\"", "\"variant\":\"x\\u0000y\"", "'variant' contains a NUL"),
        ("\"source_commit\":\"c\"", "\"source_commit\":\"\\u0000\"", "'source_commit' contains a NUL"),
    ] {
        let bad = good.replace(from, to);
        let e = citra::model::ModelSpec::from_json(&bad, "m").unwrap_err();
        assert_eq!(e.kind, ErrorKind::ModelMismatch);
        assert!(e.message.contains(field), "{field}: {}", e.message);
    }
}

#[test]
fn batch_sizes_agree() {
    // One batched call gives the same rows as separate calls.
    let m = common::fixture_model();
    let px = m.spec.raster.len();
    let (r, z) = (m.spec.recurrent_size, m.spec.latent_size);
    let n = 5;
    let bv: Vec<f32> = (0..n * px).map(|i| ((i * 7919) % 1000) as f32 / 1000.0).collect();
    let h: Vec<f32> = (0..n * r).map(|i| ((i % 13) as f32 - 6.0) / 10.0).collect();
    let noise: Vec<f32> = (0..n * z).map(|i| (i as f32).sin()).collect();
    let speed: Vec<f32> = (0..n).map(|i| i as f32 * 2.0).collect();
    let target = vec![5.0; n];
    let mask: Vec<f32> = (0..n).map(|i| (i % 2) as f32).collect();
    let all = m.run(&StepInputs { n, birdview: &bv, recurrent_state: &h, latent_noise: &noise, speed: &speed, target_speed: &target, target_speed_mask: &mask }).unwrap();
    for k in 0..n {
        let one = m
            .run(&StepInputs {
                n: 1,
                birdview: &bv[k * px..(k + 1) * px],
                recurrent_state: &h[k * r..(k + 1) * r],
                latent_noise: &noise[k * z..(k + 1) * z],
                speed: &speed[k..k + 1],
                target_speed: &target[k..k + 1],
                target_speed_mask: &mask[k..k + 1],
            })
            .unwrap();
        for j in 0..2 {
            assert!((one.action[j] - all.action[2 * k + j]).abs() < 1e-5);
        }
    }
    let e = m.run(&StepInputs { n, birdview: &bv[1..], recurrent_state: &h, latent_noise: &noise, speed: &speed, target_speed: &target, target_speed_mask: &mask }).unwrap_err();
    assert_eq!(e.kind, ErrorKind::InvalidArgument);
}

#[test]
fn the_contract_json_is_what_the_runtime_applies() {
    use citra::capi::runtime::citra_contract_json;
    let mut len = 0usize;
    assert_eq!(unsafe { citra_contract_json(std::ptr::null_mut(), 0, &mut len) }, citra::capi::status::citra_status::BufferTooSmall);
    let mut buf = vec![0 as std::ffi::c_char; len + 1];
    assert_eq!(unsafe { citra_contract_json(buf.as_mut_ptr(), buf.len(), &mut len) }, citra::capi::status::citra_status::Ok);
    let text = unsafe { std::ffi::CStr::from_ptr(buf.as_ptr()) }.to_str().unwrap();
    let j: serde_json::Value = serde_json::from_str(text).unwrap();
    assert_eq!(j["dt"], citra::model::spec::DT);
    assert_eq!(j["waypoint_radius"], citra::model::spec::WAYPOINT_RADIUS);
    assert_eq!(j["target_speed_tolerance"], citra::scene::TARGET_SPEED_TOLERANCE);
    let r = citra::render::RasterSpec::standard();
    assert_eq!(j["standard_raster"]["width"], r.width);
    assert_eq!(j["standard_raster"]["meters_per_pixel"], r.meters_per_pixel);
    let names = |v: &serde_json::Value| -> Vec<String> { v.as_array().unwrap().iter().map(|v| v.as_str().unwrap().to_string()).collect() };
    assert_eq!(names(&j["standard_raster"]["channels"]), r.channel_names());
    // "channels": every plane the renderer draws, the standard ones first.
    let known: Vec<String> = citra::render::Channel::KNOWN.iter().map(|c| c.name().to_string()).collect();
    assert_eq!(names(&j["channels"]), known);
    assert_eq!(known[..r.channels.len()], r.channel_names()[..]);
    let inputs: Vec<&str> = j["inputs"].as_array().unwrap().iter().map(|v| v["name"].as_str().unwrap()).collect();
    assert_eq!(inputs, citra::model::spec::INPUTS);
    // The fixture model (as every shipped model) declares exactly this raster.
    let m = common::fixture_model();
    assert_eq!(m.spec.raster, r);
}
