//! The model target shared by both backends.

use std::path::Path;
use std::sync::Arc;

use relight::infer::adapters::Runner;
use relight::infer::config::SlotConfig;
use relight::infer::tiling::Planar;
use relight::infer::{backend, BackendChoice, Model, Slot};

/// Loads `data` as a model on `choice`, checks it against every slot's
/// contract, and runs one 32x32 forward where a slot accepts it.
pub fn model(choice: BackendChoice, data: &[u8]) {
    // relight turns a panic inside tract into an error (catch_unwind);
    // libFuzzer's hook would abort on it first, so the default hook is put
    // back. A panic that escapes relight still aborts (libfuzzer-sys
    // catches it at the boundary) and is reported.
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let _ = std::panic::take_hook();
    });
    if backend::init(choice, None).is_err() {
        return;
    }
    let Ok(m) = Model::from_bytes(data, Path::new("fuzz.onnx")) else {
        return;
    };
    let m = Arc::new(m);
    let cfg = SlotConfig {
        size: Some(32),
        ..SlotConfig::default()
    };
    for slot in Slot::ALL {
        if let Ok(r) = Runner::new(slot, Arc::clone(&m), &cfg) {
            let c = slot.input_channels()[0] as usize;
            if let Some(x) = Planar::new(c, 32, 32, vec![0.5; c * 32 * 32]) {
                let _ = r.forward(&x);
            }
        }
    }
}
