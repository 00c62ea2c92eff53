//! DESIGN §7: masks stored as L8, LA8, RGB8, RGBA8 or L16 must all work.
//!
//! Each format carries the same binary blob (for LA8 in the grey channel with
//! a constant alpha, for RGBA8 in the alpha with black colour, so both halves
//! of the mask rule in `decode::load_mask` are exercised). Every run must exit
//! 0, write a 64x48 composite, leave the pixels far outside the blob exactly
//! as they were in the composite, and change some pixels inside it; all five
//! formats must give the same result.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{assert_dir_holds, harmonize_with, in_blob, stderr, write_scene, H, W};
use image::{DynamicImage, ImageBuffer, Luma, LumaA, Rgb, Rgba};

fn masks() -> Vec<(&'static str, DynamicImage)> {
    let on = |x, y| in_blob(x, y, W, H);
    vec![
        (
            "l8",
            DynamicImage::ImageLuma8(ImageBuffer::from_fn(W, H, |x, y| {
                Luma([if on(x, y) { 255u8 } else { 0 }])
            })),
        ),
        (
            "la8",
            DynamicImage::ImageLumaA8(ImageBuffer::from_fn(W, H, |x, y| {
                LumaA([if on(x, y) { 255u8 } else { 0 }, 255])
            })),
        ),
        (
            "rgb8",
            DynamicImage::ImageRgb8(ImageBuffer::from_fn(W, H, |x, y| {
                let v = if on(x, y) { 255u8 } else { 0 };
                Rgb([v, v, v])
            })),
        ),
        (
            "rgba8",
            DynamicImage::ImageRgba8(ImageBuffer::from_fn(W, H, |x, y| {
                Rgba([0, 0, 0, if on(x, y) { 255u8 } else { 0 }])
            })),
        ),
        (
            "l16",
            DynamicImage::ImageLuma16(ImageBuffer::from_fn(W, H, |x, y| {
                Luma([if on(x, y) { 65535u16 } else { 0 }])
            })),
        ),
    ]
}

/// True when `(x, y)` is at least 4 pixels away from the blob (outside any feathering).
fn far_outside(x: u32, y: u32) -> bool {
    (-4i64..=4).all(|dy| {
        (-4i64..=4).all(|dx| {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            nx < 0
                || ny < 0
                || nx >= i64::from(W)
                || ny >= i64::from(H)
                || !in_blob(nx as u32, ny as u32, W, H)
        })
    })
}

#[test]
fn every_mask_format_is_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let composite = image::open(&scene.composite).unwrap().to_rgb8();
    let mut results = Vec::new();
    for (name, mask) in masks() {
        let mask_path = dir.path().join(format!("mask_{name}.png"));
        mask.save(&mask_path).unwrap();
        // The file really is stored in the format under test.
        assert_eq!(
            image::open(&mask_path).unwrap().color(),
            mask.color(),
            "{name}"
        );
        let out = dir.path().join(format!("out_{name}"));
        std::fs::create_dir(&out).unwrap();
        let out_png = out.join("result.png");
        // Shadow off: this test is about masks, and the old invariant
        // (everything away from the mask untouched) then holds exactly.
        let run = harmonize_with(
            &scene.bg,
            &scene.composite,
            &mask_path,
            &out_png,
            &["--shadow", "off"],
        );
        let err = stderr(&run);
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert_eq!(run.status.code(), Some(0), "{name}: {err}");
        assert_dir_holds(&out, &["result.png"]);
        let result = image::open(&out_png).unwrap().to_rgb8();
        assert_eq!(result.dimensions(), (W, H), "{name}");
        let mut changed_inside = 0;
        for (x, y, p) in result.enumerate_pixels() {
            if far_outside(x, y) {
                assert_eq!(
                    p,
                    composite.get_pixel(x, y),
                    "{name}: pixel ({x}, {y}) outside the mask changed"
                );
            } else if in_blob(x, y, W, H) && p != composite.get_pixel(x, y) {
                changed_inside += 1;
            }
        }
        assert!(
            changed_inside > 0,
            "{name}: nothing inside the mask was harmonized"
        );
        results.push((name, result));
    }
    for (name, r) in &results[1..] {
        assert!(
            r == &results[0].1,
            "{name} mask gives another result than l8"
        );
    }
}
