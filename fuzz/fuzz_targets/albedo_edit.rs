//! Any text as an albedo edit (`--albedo-edit`: a bare edit or a `layers.json`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use relight::harmonize::{apply_edit, AlbedoEdit};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(e) = AlbedoEdit::parse(text) {
        // What parses applies to a pixel without NaN and round-trips.
        let p = apply_edit([0.2, 0.5, 0.8], &e);
        assert!(p.iter().all(|v| v.is_finite()), "{e:?} gave {p:?}");
        let again = serde_json::to_string(&e).expect("serialises");
        assert_eq!(AlbedoEdit::parse(&again).expect("a written edit parses"), e);
    }
});
