// Lets libcitra.so find libraries placed next to it (ONNX Runtime is opened
// at run time from the same folder; see src/model/runtime.rs).
fn main() {
    println!("cargo:rustc-cdylib-link-arg=-Wl,-rpath,$ORIGIN");
    println!("cargo:rerun-if-changed=build.rs");
}
