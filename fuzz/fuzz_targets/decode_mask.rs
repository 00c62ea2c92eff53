//! Any bytes as an object mask: decode, the [0,1] rule, and the checks a
//! mask must pass against its image.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use relight::decode::{check_mask, mask_from_bytes, Limits};

fuzz_target!(|data: &[u8]| {
    let limits = Limits {
        max_side: 2048,
        max_alloc: 64 << 20,
    };
    let name = Path::new("fuzz-mask");
    if let Ok(m) = mask_from_bytes(data, name, limits) {
        assert!(m.data.iter().all(|v| (0.0..=1.0).contains(v)));
        let _ = check_mask(&m, m.width, m.height, name);
        let _ = check_mask(&m, m.width + 1, m.height, name);
    }
});
