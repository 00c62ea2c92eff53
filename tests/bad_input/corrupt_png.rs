//! DESIGN §7: a file with a PNG signature followed by random bytes, given as
//! the composite, is refused with exit 1 and one line naming it; nothing is
//! written. The message stays one clean line even when the decoder's reason
//! quotes bytes from the file (a chunk type made of control characters).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::{
    assert_empty_dir, assert_one_line_error, harmonize, png_chunk, stderr, write_scene, Xorshift,
    PNG_SIGNATURE,
};

#[test]
fn corrupt_png_composite_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let mut noise = PNG_SIGNATURE.to_vec();
    noise.extend(Xorshift(12345).bytes(4096));
    // A first chunk whose type is CR, LF, ESC, BEL instead of IHDR.
    let mut control = PNG_SIGNATURE.to_vec();
    control.extend(png_chunk(&[b'\r', b'\n', 0x1b, 0x07], b"junk"));

    for (i, (name, bytes)) in [("corrupt.png", noise), ("control.png", control)]
        .into_iter()
        .enumerate()
    {
        let bad = dir.path().join(name);
        std::fs::write(&bad, &bytes).unwrap();
        let out = dir.path().join(format!("out{i}"));
        std::fs::create_dir(&out).unwrap();

        let run = harmonize(&scene.bg, &bad, &scene.mask, &out.join("result.png"));

        assert_one_line_error(&run, &bad, &["cannot decode"]);
        let err = stderr(&run);
        assert!(
            !err.trim_end_matches('\n').chars().any(char::is_control),
            "control characters in the message: {err:?}"
        );
        assert_empty_dir(&out);
    }
}
