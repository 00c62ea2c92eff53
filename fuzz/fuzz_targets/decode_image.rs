//! Any bytes through relight's image decode entry point (format guessed from
//! the content, as for a file) with tight limits, then to linear light.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use relight::color::Transfer;
use relight::decode::{raster_from_bytes, Limits};

fuzz_target!(|data: &[u8]| {
    let limits = Limits {
        max_side: 2048,
        max_alloc: 64 << 20,
    };
    if let Ok(r) = raster_from_bytes(data, Path::new("fuzz-input"), limits) {
        let lin = r.to_linear(Transfer::Srgb);
        assert_eq!(lin.data.len(), r.width() * r.height());
    }
});
