//! DESIGN §7: a valid PNG cut in half, given as the mask, is refused with exit
//! 1 and one line naming it and saying it is truncated; nothing is written.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::{
    assert_empty_dir, assert_one_line_error, background, encode, harmonize, out_dir, write_scene,
    H, W,
};
use image::{DynamicImage, ImageFormat};

#[test]
fn truncated_png_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    // The textured background compresses poorly, so half the file ends inside IDAT.
    let full = encode(&DynamicImage::ImageRgb8(background(W, H)), ImageFormat::Png);
    assert!(full.len() > 1000, "fixture too small: {} bytes", full.len());
    let bad = dir.path().join("truncated.png");
    std::fs::write(&bad, &full[..full.len() / 2]).unwrap();
    let out = out_dir(dir.path());

    let run = harmonize(&bad, &scene.composite, &scene.mask, &out.join("result.png"));

    assert_one_line_error(&run, &bad, &["truncated"]);
    assert_empty_dir(&out);
}
