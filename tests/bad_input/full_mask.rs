//! DESIGN §7: an all-white mask leaves no background: refused with exit 1 and
//! one line naming it; nothing is written.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::{
    assert_empty_dir, assert_one_line_error, harmonize, out_dir, write_scene, H, W,
};

#[test]
fn all_white_mask_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let bad = dir.path().join("white.png");
    image::GrayImage::from_pixel(W, H, image::Luma([255]))
        .save(&bad)
        .unwrap();
    let out = out_dir(dir.path());

    let run = harmonize(&scene.bg, &scene.composite, &bad, &out.join("result.png"));

    assert_one_line_error(&run, &bad, &["whole image"]);
    assert_empty_dir(&out);
}
