//! Finding ONNX Runtime: missing, foreign and too-old libraries give clear
//! errors, then the real one loads. Its own test binary (= process), since a
//! process loads ONNX Runtime once.

use std::ffi::{CStr, CString};
use std::process::Command;

use citra::capi::runtime::citra_runtime_init;
use citra::capi::status::{citra_last_error_message, citra_status};

fn init(path: &str) -> (citra_status, String) {
    let c = CString::new(path).unwrap();
    let s = unsafe { citra_runtime_init(c.as_ptr()) };
    (s, unsafe { CStr::from_ptr(citra_last_error_message()) }.to_string_lossy().into_owned())
}

/// A library that claims to be ONNX Runtime 1.10.0.
fn fake_old_runtime() -> String {
    let dir = std::env::temp_dir().join(format!("citra-fake-ort-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join("fake.c");
    std::fs::write(
        &src,
        "typedef struct { const void* (*GetApi)(unsigned); const char* (*GetVersionString)(void); } OrtApiBase;\n\
         static const void* get_api(unsigned v) { (void)v; return 0; }\n\
         static const char* version(void) { return \"1.10.0\"; }\n\
         static const OrtApiBase base = { get_api, version };\n\
         const OrtApiBase* OrtGetApiBase(void) { return &base; }\n",
    )
    .unwrap();
    let so = dir.join("libonnxruntime.so");
    let ok = Command::new("cc").args(["-shared", "-fPIC", "-o"]).arg(&so).arg(&src).status().unwrap().success();
    assert!(ok, "cc builds the fake runtime");
    so.display().to_string()
}

#[test]
fn missing_foreign_old_then_real() {
    let (s, msg) = init("/nonexistent/libonnxruntime.so");
    assert_eq!(s, citra_status::Runtime);
    assert!(msg.contains("/nonexistent/libonnxruntime.so") && msg.contains("no such file"), "{msg}");

    let (s, msg) = init("/usr/lib/x86_64-linux-gnu/libz.so.1");
    assert_eq!(s, citra_status::Runtime);
    assert!(msg.contains("OrtGetApiBase"), "{msg}");

    let (s, msg) = init(&fake_old_runtime());
    assert_eq!(s, citra_status::Runtime);
    assert!(msg.contains("version 1.10.0, older than 1.24"), "{msg}");

    let real = std::env::var("CITRA_ONNXRUNTIME").expect("set by .cargo/config.toml");
    let (s, msg) = init(&real);
    assert_eq!(s, citra_status::Ok, "{msg}");
    // Loading again from the same place is fine, from another is refused.
    assert_eq!(init(&real).0, citra_status::Ok);
    let (s, msg) = init("/somewhere/else/libonnxruntime.so");
    assert_eq!(s, citra_status::Runtime);
    assert!(msg.contains("already loaded"), "{msg}");
    assert_eq!(unsafe { citra_runtime_init(std::ptr::null()) }, citra_status::Ok);
}
