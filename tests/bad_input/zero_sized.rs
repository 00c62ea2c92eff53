//! DESIGN §7: a PNG whose IHDR announces 0x0 pixels (hand-made, with correct
//! CRCs, since the `image` crate won't write one), given as the background, is
//! refused with exit 1 and one line naming it; nothing is written.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::{
    assert_empty_dir, assert_one_line_error, crc32, harmonize, out_dir, png_chunk, png_header,
    write_scene,
};

/// The hand-made chunks are right: a 1x1 image built the same way decodes.
#[test]
fn hand_made_png_chunks_are_valid() {
    assert_eq!(crc32(b"IEND"), 0xae42_6082);
    assert_eq!(crc32(b"123456789"), 0xcbf4_3926);
    let mut png = png_header(1, 1);
    // One scanline: filter byte 0 and one RGB pixel, as a stored zlib stream.
    let raw = [0u8, 10, 20, 30];
    let mut z = vec![
        0x78,
        0x01,
        0x01,
        raw.len() as u8,
        0,
        !(raw.len() as u8),
        0xff,
    ];
    z.extend_from_slice(&raw);
    let (mut a, mut b) = (1u32, 0u32);
    for &v in &raw {
        a = (a + u32::from(v)) % 65521;
        b = (b + a) % 65521;
    }
    z.extend_from_slice(&((b << 16) | a).to_be_bytes());
    png.extend(png_chunk(b"IDAT", &z));
    png.extend(png_chunk(b"IEND", &[]));
    let img = image::load_from_memory(&png).unwrap().to_rgb8();
    assert_eq!(img.get_pixel(0, 0).0, [10, 20, 30]);
}

#[test]
fn zero_sized_png_background_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let bad = dir.path().join("zero.png");
    let mut png = png_header(0, 0);
    png.extend(png_chunk(
        b"IDAT",
        &[0x78, 0x01, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01],
    ));
    png.extend(png_chunk(b"IEND", &[]));
    std::fs::write(&bad, &png).unwrap();
    let out = out_dir(dir.path());

    let run = harmonize(&bad, &scene.composite, &scene.mask, &out.join("result.png"));

    assert_one_line_error(&run, &bad, &["empty", "0x0", "dimensions"]);
    assert_empty_dir(&out);
}
