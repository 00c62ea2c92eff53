//! DESIGN §5 and §7, batch mode: with one good subfolder and one lacking
//! `mask.*`, the good one is written, the bad one is reported in one line
//! naming it, and the exit status is 1.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::{assert_dir_holds, entries, relight, stderr, write_scene};

#[test]
fn folder_without_mask_is_reported_and_the_rest_is_done() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    let good = input.join("good");
    let bad = input.join("bad");
    std::fs::create_dir_all(&good).unwrap();
    std::fs::create_dir_all(&bad).unwrap();
    let _ = write_scene(&good);
    let bad_scene = write_scene(&bad);
    std::fs::remove_file(&bad_scene.mask).unwrap();
    let output = dir.path().join("out");

    let run = relight([
        "harmonize".as_ref(),
        "--input-dir".as_ref(),
        input.as_os_str(),
        "--output-dir".as_ref(),
        output.as_os_str(),
    ]);

    let err = stderr(&run);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(run.status.code(), Some(1), "{err}");
    assert_dir_holds(&output, &["good.light.json", "good.png"]);
    let img = image::open(output.join("good.png")).unwrap();
    assert_eq!(
        (img.width(), img.height()),
        (crate::common::W, crate::common::H)
    );
    let light: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(output.join("good.light.json")).unwrap())
            .unwrap();
    assert!(light["direction"].is_array() && light["ambient"].is_number());

    // One line for the bad folder, naming it and what it lacks, and one
    // summary line naming the input folder; nothing about the good one.
    let lines: Vec<&str> = err.lines().collect();
    let bad_name = bad.display().to_string();
    let about_bad: Vec<&&str> = lines.iter().filter(|l| l.contains(&bad_name)).collect();
    assert_eq!(
        about_bad.len(),
        1,
        "one line must report {bad_name}:\n{err}"
    );
    assert!(about_bad[0].contains("missing mask"), "{}", about_bad[0]);
    assert!(
        !lines
            .iter()
            .any(|l| l.contains(&good.display().to_string())),
        "{err}"
    );
    assert_eq!(lines.len(), 2, "{err}");
    assert!(lines[1].contains("1 of 2 folders failed"), "{err}");
    assert!(lines[1].ends_with(&input.display().to_string()), "{err}");
    // The bad folder's files are untouched.
    assert_eq!(entries(&bad), ["bg.png", "composite.png"]);
}
