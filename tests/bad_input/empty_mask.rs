//! DESIGN §7: an all-black mask is refused with exit 1 and one line naming it
//! and saying it is empty; nothing is written.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::{
    assert_empty_dir, assert_one_line_error, harmonize, out_dir, write_scene, H, W,
};

#[test]
fn all_black_mask_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let bad = dir.path().join("black.png");
    image::GrayImage::new(W, H).save(&bad).unwrap();
    let out = out_dir(dir.path());

    let run = harmonize(&scene.bg, &scene.composite, &bad, &out.join("result.png"));

    assert_one_line_error(&run, &bad, &["mask is empty"]);
    assert_empty_dir(&out);
}
