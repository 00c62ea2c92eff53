//! DESIGN §7: an output path that is one of the inputs is refused (exit 1, one
//! line naming it), whether spelt the same or differently, for `--out` and
//! `--light-json`, and so is a `--layers` folder whose layer files would
//! replace inputs. The inputs stay byte-identical; nothing else is written.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::{assert_dir_holds, assert_one_line_error, harmonize, relight, write_scene};

#[test]
fn output_equal_to_the_composite_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let original = std::fs::read(&scene.composite).unwrap();
    let other_spelling = dir.path().join(".").join("composite.png");

    for out in [&scene.composite, &other_spelling] {
        let run = harmonize(&scene.bg, &scene.composite, &scene.mask, out);
        assert_one_line_error(&run, out, &["overwrite an input"]);
        assert_eq!(std::fs::read(&scene.composite).unwrap(), original);
        assert_dir_holds(dir.path(), &["bg.png", "composite.png", "mask.png"]);
    }
}

#[test]
fn light_json_equal_to_the_mask_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let original = std::fs::read(&scene.mask).unwrap();
    let out = dir.path().join("result.png");

    let run = relight([
        "harmonize".as_ref(),
        "--bg".as_ref(),
        scene.bg.as_os_str(),
        "--composite".as_ref(),
        scene.composite.as_os_str(),
        "--mask".as_ref(),
        scene.mask.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--light-json".as_ref(),
        scene.mask.as_os_str(),
    ]);

    assert_one_line_error(&run, &scene.mask, &["overwrite an input"]);
    assert_eq!(std::fs::read(&scene.mask).unwrap(), original);
    assert_dir_holds(dir.path(), &["bg.png", "composite.png", "mask.png"]);
}

/// `--layers` into the folder of the inputs would write its own `composite.png`
/// and `mask.png` over them: refused before any work, inputs untouched.
#[test]
fn layers_over_the_inputs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let composite = std::fs::read(&scene.composite).unwrap();
    let mask = std::fs::read(&scene.mask).unwrap();
    let out = dir.path().join("result.png");

    let run = relight([
        "harmonize".as_ref(),
        "--bg".as_ref(),
        scene.bg.as_os_str(),
        "--composite".as_ref(),
        scene.composite.as_os_str(),
        "--mask".as_ref(),
        scene.mask.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--layers".as_ref(),
        dir.path().as_os_str(),
    ]);

    // The first input a layer would overwrite (in writing order) is named: the mask.
    assert_one_line_error(&run, &scene.mask, &["overwrite an input"]);
    assert_eq!(std::fs::read(&scene.composite).unwrap(), composite);
    assert_eq!(std::fs::read(&scene.mask).unwrap(), mask);
    assert_dir_holds(dir.path(), &["bg.png", "composite.png", "mask.png"]);
}
