//! DESIGN §7: a mask of another size than the composite is refused with exit 1
//! and one line naming it and both sizes; nothing is written.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::{
    assert_empty_dir, assert_one_line_error, blob_mask, harmonize, out_dir, write_scene, H, W,
};

#[test]
fn mask_of_another_size_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let bad = dir.path().join("small_mask.png");
    blob_mask(W / 2, H / 2).save(&bad).unwrap();
    let out = out_dir(dir.path());

    let run = harmonize(&scene.bg, &scene.composite, &bad, &out.join("result.png"));

    let line = assert_one_line_error(&run, &bad, &["32x24"]);
    assert!(
        line.contains("64x48"),
        "the message must give the image size: {line}"
    );
    assert_empty_dir(&out);
}
