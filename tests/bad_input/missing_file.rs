//! DESIGN §7: an input path that doesn't exist (background, composite or mask)
//! gives exit 1 and one line naming it; nothing is written.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::{assert_empty_dir, assert_one_line_error, harmonize, out_dir, write_scene};

#[test]
fn missing_inputs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let missing = dir.path().join("does_not_exist.png");
    let out = out_dir(dir.path());
    let result = out.join("result.png");

    for run in [
        harmonize(&missing, &scene.composite, &scene.mask, &result),
        harmonize(&scene.bg, &missing, &scene.mask, &result),
        harmonize(&scene.bg, &scene.composite, &missing, &result),
    ] {
        assert_one_line_error(&run, &missing, &["no such file", "not found"]);
        assert_empty_dir(&out);
    }
}
