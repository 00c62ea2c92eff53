//! DESIGN §7: a float EXR holding a NaN (written by the `image` crate's
//! OpenEXR encoder), given as the composite or as the background, is refused
//! with exit 1 and one line naming it and saying NaN; a negative value is
//! refused the same way. Nothing is written.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use crate::common::{
    assert_empty_dir, assert_one_line_error, background, composite, harmonize, write_scene, H, W,
};
use image::{DynamicImage, Rgb32FImage};

/// The composite as linear float EXR with `value` put into one channel of one pixel.
fn exr_with(dir: &Path, name: &str, value: f32) -> PathBuf {
    let srgb = composite(&background(W, H));
    let mut img: Rgb32FImage = DynamicImage::ImageRgb8(srgb).to_rgb32f();
    img.get_pixel_mut(5, 7).0[1] = value;
    let path = dir.join(name);
    DynamicImage::ImageRgb32F(img).save(&path).unwrap();
    // The encoder kept the bad value.
    let back = image::open(&path).unwrap().to_rgb32f();
    let v = back.get_pixel(5, 7).0[1];
    assert!(v.is_nan() == value.is_nan() && (value.is_nan() || v == value));
    path
}

#[test]
fn nan_in_exr_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let nan = exr_with(dir.path(), "nan.exr", f32::NAN);
    let negative = exr_with(dir.path(), "negative.exr", -0.5);

    let cases: [(&str, &Path, &Path, &Path, &str); 3] = [
        ("nan composite", &scene.bg, &nan, &nan, "NaN"),
        ("nan background", &nan, &scene.composite, &nan, "NaN"),
        (
            "negative composite",
            &scene.bg,
            &negative,
            &negative,
            "negative",
        ),
    ];
    for (i, (case, bg, comp, bad, what)) in cases.into_iter().enumerate() {
        let out = dir.path().join(format!("out{i}"));
        std::fs::create_dir(&out).unwrap();
        let run = harmonize(bg, comp, &scene.mask, &out.join("result.png"));
        eprintln!("{case}");
        assert_one_line_error(&run, bad, &[what]);
        assert_empty_dir(&out);
    }
}
