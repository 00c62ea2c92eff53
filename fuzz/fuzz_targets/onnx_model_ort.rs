//! Any bytes as an ONNX model on ONNX Runtime (when its library is found:
//! `ORT_DYLIB_PATH` or `$VIRTUAL_ENV`; else every input is skipped).
#![no_main]

use libfuzzer_sys::fuzz_target;
use relight::infer::BackendChoice;

mod common;

fuzz_target!(|data: &[u8]| {
    common::model(BackendChoice::OnnxRuntime, data);
});
