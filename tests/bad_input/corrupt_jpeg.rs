//! DESIGN §7: corrupt JPEGs, given as the background, are refused with exit 1
//! and one line naming the file and saying it cannot be decoded; nothing is
//! written. Three kinds of corruption: noise right after the start-of-image
//! marker, a frame header (SOF0) announcing zero components, and a Huffman
//! table (DHT) overwritten with junk.
//!
//! (Noise inside the entropy-coded scan data is not detectable in general:
//! the decoder produces garbage pixels and the run succeeds. Not tested.)

#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::{
    assert_empty_dir, assert_one_line_error, background, encode, harmonize, write_scene, Xorshift,
    H, W,
};
use image::{DynamicImage, ImageFormat};

fn marker(bytes: &[u8], code: u8) -> usize {
    bytes
        .windows(2)
        .position(|w| w == [0xff, code])
        .expect("marker present in the fixture")
}

#[test]
fn corrupt_jpeg_background_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let valid = encode(
        &DynamicImage::ImageRgb8(background(W, H)),
        ImageFormat::Jpeg,
    );

    // SOI, the start of an APP0 marker, then noise.
    let mut noise = vec![0xff, 0xd8, 0xff, 0xe0];
    noise.extend(Xorshift(777).bytes(4096));
    // SOF0: marker(2) length(2) precision(1) height(2) width(2) components(1).
    let mut no_components = valid.clone();
    no_components[marker(&valid, 0xc0) + 9] = 0;
    // DHT: marker(2) length(2), then class/index and code counts: junk.
    let mut bad_huffman = valid.clone();
    let dht = marker(&valid, 0xc4);
    bad_huffman[dht + 4..dht + 40].fill(0xaa);

    let cases = [
        ("noise.jpg", noise, "cannot decode"),
        ("no_components.jpg", no_components, "components"),
        ("bad_huffman.jpg", bad_huffman, "huffman"),
    ];
    for (i, (name, bytes, what)) in cases.into_iter().enumerate() {
        let bad = dir.path().join(name);
        std::fs::write(&bad, &bytes).unwrap();
        let out = dir.path().join(format!("out{i}"));
        std::fs::create_dir(&out).unwrap();

        let run = harmonize(&bad, &scene.composite, &scene.mask, &out.join("result.png"));

        assert_one_line_error(&run, &bad, &[what]);
        assert_empty_dir(&out);
    }
}
