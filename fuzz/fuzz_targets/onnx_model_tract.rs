//! Any bytes as an ONNX model on the tract backend: load, then the contract
//! check of every slot, then one forward where the contract accepts it.
#![no_main]

use libfuzzer_sys::fuzz_target;
use relight::infer::BackendChoice;

mod common;

fuzz_target!(|data: &[u8]| {
    common::model(BackendChoice::Tract, data);
});
