//! DESIGN §7: `compose` with an object photo that has no alpha channel and no
//! `--mask` is refused with exit 1 and one line naming the object photo; so is
//! one whose alpha is fully opaque (it cuts nothing out). Nothing is written.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use crate::common::{
    assert_empty_dir, assert_one_line_error, background, object_rgb, out_dir, relight, H, W,
};
use image::DynamicImage;

fn compose(bg: &Path, fg: &Path, out: &Path) -> std::process::Output {
    relight([
        "compose".as_ref(),
        "--bg".as_ref(),
        bg.as_os_str(),
        "--fg".as_ref(),
        fg.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ])
}

#[test]
fn object_without_alpha_or_mask_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let bg = dir.path().join("bg.png");
    background(W, H).save(&bg).unwrap();
    let rgb = dir.path().join("rgb.png");
    object_rgb(24, 24).save(&rgb).unwrap();
    let opaque = dir.path().join("opaque.png");
    DynamicImage::ImageRgb8(object_rgb(24, 24))
        .to_rgba8()
        .save(&opaque)
        .unwrap();
    let out = out_dir(dir.path());

    for fg in [&rgb, &opaque] {
        let run = compose(&bg, fg, &out.join("result.png"));
        assert_one_line_error(&run, fg, &["no alpha channel and no mask"]);
        assert_empty_dir(&out);
    }
}
