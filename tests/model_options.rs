//! ONNX Runtime session options (issue 12 item 7): thread counts and the
//! graph optimisation level given at load time, read back from the model,
//! checked at the C boundary; the model's answers do not depend on them
//! beyond float rounding.

mod common;

use std::ffi::CString;
use std::ptr::{null, null_mut};

use citra::capi::model::{citra_model, citra_model_free};
use citra::capi::model_options::*;
use citra::capi::status::citra_status;
use citra::model::{Model, OptimizationLevel, SessionOptions, StepInputs};

fn defaults() -> citra_model_options {
    let mut o = citra_model_options { size: std::mem::size_of::<citra_model_options>(), intra_op_threads: 9, inter_op_threads: 9, parallel_execution: true, optimization_level: 9, allow_spinning: false };
    assert_eq!(unsafe { citra_model_options_default(&mut o) }, citra_status::Ok);
    o
}

fn fixture_path() -> CString {
    CString::new(common::root().join("onnx/models/fixture.onnx").to_str().unwrap()).unwrap()
}

#[test]
fn defaults_are_one_thread_and_every_optimisation() {
    let o = defaults();
    assert_eq!((o.intra_op_threads, o.inter_op_threads, o.parallel_execution, o.allow_spinning), (1, 1, false, true));
    assert_eq!(o.optimization_level, citra_optimization_level::All as u32);
    // The plain loaders use the same defaults.
    let m = common::fixture_model();
    assert_eq!(m.options, SessionOptions::default());
}

#[test]
fn options_are_applied_and_read_back() {
    citra::model::runtime::init(None).unwrap();
    let mut o = defaults();
    o.intra_op_threads = 2;
    o.inter_op_threads = 3;
    o.parallel_execution = true;
    o.optimization_level = citra_optimization_level::Basic as u32;
    o.allow_spinning = false;
    let mut m: *mut citra_model = null_mut();
    assert_eq!(unsafe { citra_model_load_file_with_options(fixture_path().as_ptr(), &o, &mut m) }, citra_status::Ok);
    let mut back = citra_model_options { size: std::mem::size_of::<citra_model_options>(), intra_op_threads: 0, inter_op_threads: 0, parallel_execution: false, optimization_level: 0, allow_spinning: true };
    assert_eq!(unsafe { citra_model_get_options(m, &mut back) }, citra_status::Ok);
    assert_eq!((back.intra_op_threads, back.inter_op_threads, back.parallel_execution, back.optimization_level, back.allow_spinning), (2, 3, true, 1, false));
    unsafe { citra_model_free(m) };
    // NULL options: the defaults; the embedded model and bytes take options too.
    let mut d: *mut citra_model = null_mut();
    assert_eq!(unsafe { citra_model_load_default_with_options(null(), &mut d) }, citra_status::Ok);
    assert_eq!(unsafe { citra_model_get_options(d, &mut back) }, citra_status::Ok);
    assert_eq!(back.intra_op_threads, 1);
    unsafe { citra_model_free(d) };
    let bytes = std::fs::read(common::root().join("onnx/models/fixture.onnx")).unwrap();
    o.intra_op_threads = 0; // ONNX Runtime's choice
    assert_eq!(unsafe { citra_model_load_bytes_with_options(bytes.as_ptr(), bytes.len(), &o, &mut d) }, citra_status::Ok);
    unsafe { citra_model_free(d) };
}

#[test]
fn bad_options_are_refused_and_out_is_unchanged() {
    citra::model::runtime::init(None).unwrap();
    let path = fixture_path();
    let mut m: *mut citra_model = null_mut();
    let mut bad = defaults();
    bad.optimization_level = 4;
    assert_eq!(unsafe { citra_model_load_file_with_options(path.as_ptr(), &bad, &mut m) }, citra_status::InvalidArgument);
    let mut bad = defaults();
    bad.intra_op_threads = 5000;
    assert_eq!(unsafe { citra_model_load_file_with_options(path.as_ptr(), &bad, &mut m) }, citra_status::InvalidArgument);
    let mut bad = defaults();
    bad.size = 0;
    assert_eq!(unsafe { citra_model_load_file_with_options(path.as_ptr(), &bad, &mut m) }, citra_status::InvalidArgument);
    assert!(m.is_null());
    let o = defaults();
    assert_eq!(unsafe { citra_model_load_file_with_options(path.as_ptr(), &o, null_mut()) }, citra_status::NullPointer);
    assert_eq!(unsafe { citra_model_load_file_with_options(null(), &o, &mut m) }, citra_status::NullPointer);
    assert_eq!(unsafe { citra_model_load_bytes_with_options(null(), 0, &o, &mut m) }, citra_status::ModelFormat);
    let mut out = defaults();
    assert_eq!(unsafe { citra_model_get_options(null(), &mut out) }, citra_status::NullPointer);
    assert_eq!(unsafe { citra_model_options_default(null_mut()) }, citra_status::NullPointer);
    assert!(m.is_null());
}

/// Threads and optimisation levels change only the rounding of the
/// answers, not the answers.
#[test]
fn answers_agree_across_options() {
    let path = common::root().join("onnx/models/default.onnx");
    let base = Model::from_file(&path).unwrap();
    let (px, r, z) = (base.spec.raster.len(), base.spec.recurrent_size, base.spec.latent_size);
    let n = 4;
    let bv: Vec<f32> = (0..n * px).map(|i| ((i * 7919) % 1000) as f32 / 1000.0).collect();
    let h: Vec<f32> = (0..n * r).map(|i| ((i % 13) as f32 - 6.0) / 10.0).collect();
    let noise: Vec<f32> = (0..n * z).map(|i| (i as f32).sin()).collect();
    let speed: Vec<f32> = (0..n).map(|i| i as f32 * 2.0).collect();
    let (target, mask) = (vec![5.0; n], vec![1.0; n]);
    let x = StepInputs { n, birdview: &bv, recurrent_state: &h, latent_noise: &noise, speed: &speed, target_speed: &target, target_speed_mask: &mask };
    let want = base.run(&x).unwrap();
    for opts in [
        SessionOptions { intra_op_threads: 2, allow_spinning: false, ..Default::default() },
        SessionOptions { optimization_level: OptimizationLevel::Disable, ..Default::default() },
        SessionOptions { parallel_execution: true, inter_op_threads: 2, optimization_level: OptimizationLevel::Extended, ..Default::default() },
    ] {
        let m = Model::from_file_with(&path, &opts).unwrap();
        assert_eq!(m.options, opts);
        let got = m.run(&x).unwrap();
        for (a, b) in got.action.iter().chain(&got.next_recurrent_state).zip(want.action.iter().chain(&want.next_recurrent_state)) {
            assert!((a - b).abs() <= 1e-4 * (1.0 + b.abs()), "{opts:?}: {a} vs {b}");
        }
    }
}
