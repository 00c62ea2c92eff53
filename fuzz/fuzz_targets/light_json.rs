//! Any text as a light record (`--light-from`, `light.json`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use relight::light::LightJson;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(l) = LightJson::parse(text) {
        assert!(l.strength().is_finite() && l.ambient >= 0.0);
        assert!(l
            .color
            .iter()
            .chain(&l.ambient_color)
            .all(|v| v.is_finite() && *v >= 0.0));
        let again = serde_json::to_string(&l.to_json()).expect("serialises");
        LightJson::parse(&again).expect("a written light parses");
    }
});
