//! Any text as the model configuration (`relight.toml`): parse, then read
//! every slot's choice and settings as the stage builder does (the files it
//! names are not opened: loading models is the ONNX targets' job).
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use relight::infer::{stages::needs_backend, Config, Slot};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(cfg) = Config::parse(text, Path::new("/nonexistent/fuzz/relight.toml")) {
        for slot in Slot::ALL {
            let _ = cfg.choice(slot);
            let _ = cfg.slot(slot);
        }
        let _ = needs_backend(&cfg);
    }
});
