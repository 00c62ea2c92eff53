//! DESIGN §7: a valid JPEG cut short, given as the composite.
//!
//! What the binary really does, pinned here (the JPEG decoder, zune-jpeg via
//! `image`, pads missing entropy-coded data instead of failing, as browsers do):
//! - cut inside the header segments (quantisation/Huffman tables, which is
//!   where "half the file" falls for this small 64x48 image): exit 1, one line
//!   naming the file and saying bytes are missing, nothing written;
//! - cut inside the scan data (after SOS): the image decodes, padded; the
//!   binary exits 0 and writes a valid 64x48 composite and nothing else.
//!   Refusing it would need a marker walk checking for EOI before decoding.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::{
    assert_dir_holds, assert_empty_dir, assert_one_line_error, background, composite, encode,
    harmonize, stderr, write_scene, H, W,
};
use image::{DynamicImage, ImageFormat};

/// A valid baseline JPEG of the composite and the offset of its SOS marker.
fn jpeg() -> (Vec<u8>, usize) {
    let full = encode(
        &DynamicImage::ImageRgb8(composite(&background(W, H))),
        ImageFormat::Jpeg,
    );
    let sos = full
        .windows(2)
        .position(|w| w == [0xff, 0xda])
        .expect("a JPEG has an SOS marker");
    (full, sos)
}

#[test]
fn jpeg_cut_in_half_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let (full, sos) = jpeg();
    let half = full.len() / 2;
    assert!(
        half < sos,
        "the cut must fall in the headers ({half} >= SOS at {sos})"
    );
    let bad = dir.path().join("truncated.jpg");
    std::fs::write(&bad, &full[..half]).unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();

    let run = harmonize(&scene.bg, &bad, &scene.mask, &out.join("result.png"));

    assert_one_line_error(
        &run,
        &bad,
        &["truncated", "not enough bytes", "unexpected end", "eof"],
    );
    assert_empty_dir(&out);
}

#[test]
fn jpeg_cut_in_its_scan_data_is_padded_and_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let (full, sos) = jpeg();
    let cut = sos + (full.len() - sos) / 2;
    let bad = dir.path().join("truncated.jpg");
    std::fs::write(&bad, &full[..cut]).unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let result = out.join("result.png");

    let run = harmonize(&scene.bg, &bad, &scene.mask, &result);

    let err = stderr(&run);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(run.status.code(), Some(0), "{err}");
    assert_dir_holds(&out, &["result.png"]);
    let img = image::open(&result).unwrap();
    assert_eq!((img.width(), img.height()), (W, H));
}
