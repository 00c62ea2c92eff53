//! DESIGN §7: an output that cannot be written gives exit 1 and one line
//! naming it and saying it cannot be written, and leaves nothing behind (no
//! partial output, no temporary file):
//! - `--out` into a folder that doesn't exist (refused before any work);
//! - `--out` into a read-only folder (skipped when running as root, where the
//!   permission bits don't stop writes);
//! - `--out` naming an existing folder (the final rename fails, even as root).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::os::unix::fs::PermissionsExt;

use crate::common::{assert_empty_dir, assert_one_line_error, entries, harmonize, write_scene};

#[test]
fn output_into_missing_folder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let before = entries(dir.path());
    let out = dir.path().join("no_such_folder").join("result.png");

    let run = harmonize(&scene.bg, &scene.composite, &scene.mask, &out);

    assert_one_line_error(&run, &out, &["cannot write", "does not exist"]);
    assert_eq!(entries(dir.path()), before, "nothing may be created");
}

#[test]
fn output_into_read_only_folder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let ro = dir.path().join("read_only");
    std::fs::create_dir(&ro).unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    // As root (or with CAP_DAC_OVERRIDE) the mode doesn't stop writes: skip.
    let probe = ro.join("probe");
    if std::fs::write(&probe, b"x").is_ok() {
        std::fs::remove_file(&probe).unwrap();
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
        eprintln!("note: read-only folder sub-case skipped: this user can write into a 0o555 folder (root?)");
        return;
    }
    let out = ro.join("result.png");

    let run = harmonize(&scene.bg, &scene.composite, &scene.mask, &out);

    // Restore the mode first so the temporary folder can be removed whatever happens.
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
    assert_one_line_error(&run, &out, &["cannot write"]);
    assert_empty_dir(&ro);
}

#[test]
fn output_onto_an_existing_folder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let out_dir = dir.path().join("out");
    std::fs::create_dir(&out_dir).unwrap();
    // A folder sits where the output file should go: the rename over it fails.
    let out = out_dir.join("result.png");
    std::fs::create_dir(&out).unwrap();

    let run = harmonize(&scene.bg, &scene.composite, &scene.mask, &out);

    assert_one_line_error(&run, &out, &["cannot write"]);
    // No temporary file left next to it, and the folder is untouched.
    assert_eq!(entries(&out_dir), ["result.png"]);
    assert!(out.is_dir());
    assert_empty_dir(&out);
}
