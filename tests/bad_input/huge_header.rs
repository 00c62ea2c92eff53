//! DESIGN §7: a PNG header announcing 100000x100000 pixels (valid CRC, no
//! pixel data), given as the composite, is refused by the decoder limits
//! before anything is allocated: exit 1, one line naming it and saying it is
//! too large, quickly; nothing is written. The same for a header within the
//! side limit whose pixel buffer would exceed the allocation limit.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

use crate::common::{
    assert_empty_dir, assert_one_line_error, harmonize, out_dir, png_chunk, png_header, write_scene,
};

#[test]
fn huge_png_header_is_refused_fast() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let bad = dir.path().join("huge.png");
    std::fs::write(&bad, png_header(100_000, 100_000)).unwrap();
    let out = out_dir(dir.path());

    let t0 = Instant::now();
    let run = harmonize(&scene.bg, &bad, &scene.mask, &out.join("result.png"));
    let took = t0.elapsed();

    // The limits message proves the header was refused before the pixel
    // buffer was allocated (a lazily zeroed 30 GB allocation could itself be
    // quick, so the time bound only guards against a slow path).
    assert_one_line_error(&run, &bad, &["too large"]);
    assert!(took < Duration::from_secs(5), "took {took:?}");
    assert_empty_dir(&out);
}

/// Within the side limit (30 000 px) but over the 2 GiB allocation limit:
/// 29 000 x 29 000 RGB8 is 2.5 GB of pixels. An IDAT chunk follows the header
/// (a zlib header and nothing else), so the decoder is built and only the
/// allocation check can stop it before the pixel buffer is allocated.
#[test]
fn png_header_over_the_allocation_limit_is_refused_fast() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let bad = dir.path().join("bomb.png");
    let mut png = png_header(29_000, 29_000);
    png.extend(png_chunk(b"IDAT", &[0x78, 0x01]));
    png.extend(png_chunk(b"IEND", &[]));
    std::fs::write(&bad, png).unwrap();
    let out = out_dir(dir.path());

    let t0 = Instant::now();
    let run = harmonize(&scene.bg, &bad, &scene.mask, &out.join("result.png"));
    let took = t0.elapsed();

    assert_one_line_error(&run, &bad, &["too large"]);
    assert!(took < Duration::from_secs(5), "took {took:?}");
    assert_empty_dir(&out);
}
