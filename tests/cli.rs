//! Behaviour of the command line on small generated scenes: the commands,
//! their outputs, exit codes and the layer files.

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::{Command, Output};

use image::{Rgb, RgbImage, Rgba, RgbaImage};

fn relight(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_relight"))
        .args(args)
        .output()
        .unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A 96x64 background lit from the left, a composite with a flat grey square, its mask.
fn scene(dir: &Path) {
    let bg = RgbImage::from_fn(96, 64, |x, y| {
        let v = (200.0 - x as f32 * 1.2 + (y % 8) as f32) as u8;
        Rgb([v, (f32::from(v) * 0.9) as u8, (f32::from(v) * 0.8) as u8])
    });
    bg.save(dir.join("bg.png")).unwrap();
    let mut comp = bg.clone();
    let mut mask = image::GrayImage::new(96, 64);
    for y in 20..44 {
        for x in 36..60 {
            comp.put_pixel(x, y, Rgb([120, 140, 160]));
            mask.put_pixel(x, y, image::Luma([255]));
        }
    }
    comp.save(dir.join("composite.png")).unwrap();
    mask.save(dir.join("mask.png")).unwrap();
}

#[test]
fn no_arguments_without_a_display_prints_usage() {
    // With a display, `relight` alone opens the editor (DESIGN §5); without one
    // it explains the commands and why no window opened.
    let out = Command::new(env!("CARGO_BIN_EXE_relight"))
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stdout).contains("relight harmonize"));
    assert!(String::from_utf8_lossy(&out.stderr).contains("display"));
}

#[test]
fn help_explains_every_flag() {
    for cmd in ["harmonize", "compose", "estimate-light"] {
        let out = relight(&[cmd, "--help"]);
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        for line in text.lines().filter(|l| l.trim_start().starts_with("--")) {
            assert!(
                line.trim().contains("  "),
                "{cmd}: flag without help: {line}"
            );
        }
    }
}

#[test]
fn usage_errors_exit_2() {
    assert_eq!(
        relight(&["harmonize", "--bg", "x.png"]).status.code(),
        Some(2)
    );
    assert_eq!(
        relight(&["compose", "--bg", "a", "--fg", "b", "--out", "c.png", "--scale", "-1"])
            .status
            .code(),
        Some(2)
    );
    assert_eq!(relight(&["frobnicate"]).status.code(), Some(2));
}

#[test]
fn harmonize_writes_output_light_and_layers() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path());
    let d = dir.path();
    let out = d.join("out.png");
    let layers = d.join("layers");
    let light = d.join("light.json");
    let r = relight(&[
        "harmonize",
        "--bg",
        s(&d.join("bg.png")),
        "--composite",
        s(&d.join("composite.png")),
        "--mask",
        s(&d.join("mask.png")),
        "--out",
        s(&out),
        "--light-json",
        s(&light),
        "--layers",
        s(&layers),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let img = image::open(&out).unwrap();
    assert_eq!((img.width(), img.height()), (96, 64));
    for f in [
        "albedo.png",
        "albedo.exr",
        "shading.png",
        "shading.exr",
        "shading_rgb.exr",
        "normals.png",
        "depth.png",
        "mask.png",
        "lambertian.png",
        "refined_shading.png",
        "harmonized_albedo.png",
        "composite.png",
        "bg_albedo.png",
        "bg_shading.exr",
        "bg_shading_rgb.exr",
        "bg_normals.png",
        "light.json",
        "layers.json",
    ] {
        assert!(layers.join(f).is_file(), "missing layer {f}");
    }
    // The folder holds exactly the files the CLI checks before writing.
    let mut written: Vec<String> = std::fs::read_dir(&layers)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    written.sort();
    let mut expected: Vec<String> = relight::pipeline::layer_names()
        .map(|f| f.to_string())
        .collect();
    expected.sort();
    assert_eq!(written, expected);
    let normals = image::open(layers.join("normals.png")).unwrap();
    assert_eq!(normals.color(), image::ColorType::Rgb16);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&light).unwrap()).unwrap();
    assert!(
        json["direction"].is_array() && json["strength"].is_number() && json["ambient"].is_number()
    );
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(layers.join("layers.json")).unwrap())
            .unwrap();
    assert_eq!(info["light_origin"], "estimated", "no --light given");
}

#[test]
fn manual_light_changes_the_object_only() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path());
    let d = dir.path();
    let run = |light: &str, out: &Path| {
        let r = relight(&[
            "harmonize",
            "--bg",
            s(&d.join("bg.png")),
            "--composite",
            s(&d.join("composite.png")),
            "--mask",
            s(&d.join("mask.png")),
            "--out",
            s(out),
            "--light",
            light,
            "--ambient",
            "0.1",
            "--no-albedo",
        ]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        image::open(out).unwrap().to_rgb8()
    };
    let left = run("-0.9,0,0.4", &d.join("l.png"));
    let right = run("0.9,0,0.4", &d.join("r.png"));
    // Outside the square both equal the input; inside they differ.
    let input = image::open(d.join("composite.png")).unwrap().to_rgb8();
    assert_eq!(left.get_pixel(5, 5), input.get_pixel(5, 5));
    assert_eq!(right.get_pixel(90, 60), input.get_pixel(90, 60));
    let inside_differs =
        (20..44).any(|y| (36..60).any(|x| left.get_pixel(x, y) != right.get_pixel(x, y)));
    assert!(inside_differs, "the light direction had no effect");
}

#[test]
fn compose_places_an_rgba_object() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path());
    let d = dir.path();
    let fg = RgbaImage::from_fn(20, 30, |x, y| {
        let inside = (x as i32 - 10).pow(2) * 9 + (y as i32 - 15).pow(2) * 4 < 900;
        Rgba([200, 80, 60, if inside { 255 } else { 0 }])
    });
    fg.save(d.join("fg.png")).unwrap();
    let out = d.join("c.png");
    let r = relight(&[
        "compose",
        "--bg",
        s(&d.join("bg.png")),
        "--fg",
        s(&d.join("fg.png")),
        "--at",
        "30,30",
        "--scale",
        "1.5",
        "--out",
        s(&out),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let img = image::open(&out).unwrap().to_rgb8();
    let bg = image::open(d.join("bg.png")).unwrap().to_rgb8();
    assert_eq!(img.get_pixel(90, 5), bg.get_pixel(90, 5));
    assert_ne!(img.get_pixel(30, 30), bg.get_pixel(30, 30));
    // Placed wholly outside the frame is an input error.
    let r = relight(&[
        "compose",
        "--bg",
        s(&d.join("bg.png")),
        "--fg",
        s(&d.join("fg.png")),
        "--at",
        "-500,30",
        "--out",
        s(&d.join("x.png")),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(!d.join("x.png").exists());
}

#[test]
fn estimate_light_prints_json() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path());
    let r = relight(&[
        "estimate-light",
        "--image",
        s(&dir.path().join("bg.png")),
        "--json",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let json: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let d: Vec<f64> = json["direction"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!((d.iter().map(|v| v * v).sum::<f64>().sqrt() - 1.0).abs() < 1e-4);
    assert!(json["ambient"].as_f64().unwrap() >= 0.0);
}

#[test]
fn estimate_light_with_given_normals() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A sphere lit from the upper left, with its exact normals.
    let (w, h) = (64u32, 64u32);
    let l = glam::Vec3::new(-0.5, 0.5, 0.7).normalize();
    let mut img = RgbImage::new(w, h);
    let mut nimg = image::ImageBuffer::<Rgb<u16>, Vec<u16>>::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let u = (x as f32 + 0.5) / w as f32 * 2.0 - 1.0;
            let v = 1.0 - (y as f32 + 0.5) / h as f32 * 2.0;
            // A black surround: it falls outside the light fit's valid pixels,
            // so the fit sees the sphere only (Retinex keeps its smooth shading).
            let inside = u * u + v * v < 1.0;
            let n = if inside {
                glam::Vec3::new(u, v, (1.0 - u * u - v * v).sqrt())
            } else {
                glam::Vec3::Z
            };
            let shade = if inside { 0.6 * n.dot(l) + 0.2 } else { 0.0 };
            let e = relight::color::encode_u8(relight::color::Transfer::Srgb, shade * 0.8);
            img.put_pixel(x, y, Rgb([e, e, e]));
            nimg.put_pixel(
                x,
                y,
                Rgb([n.x, n.y, n.z].map(|c| ((c + 1.0) * 0.5 * 65535.0).round() as u16)),
            );
        }
    }
    img.save(d.join("sphere.png")).unwrap();
    nimg.save(d.join("normals.png")).unwrap();
    let r = relight(&[
        "estimate-light",
        "--image",
        s(&d.join("sphere.png")),
        "--normals",
        s(&d.join("normals.png")),
        "--json",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let json: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let dir: Vec<f32> = json["direction"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap() as f32)
        .collect();
    let angle = glam::Vec3::from_slice(&dir).angle_between(l).to_degrees();
    assert!(angle < 10.0, "light off by {angle} degrees: {dir:?}");
}

/// A 128x96 room: a wall (rows < 40) over a floor of another colour, and a
/// composite with a grey box standing on the floor at `box_rows` x `box_cols`.
fn room(dir: &Path, box_rows: std::ops::Range<u32>, box_cols: std::ops::Range<u32>) {
    let bg = RgbImage::from_fn(128, 96, |x, y| {
        if y < 40 {
            Rgb([200, 190, 170])
        } else {
            let v = (150 + (x + y) % 3) as u8;
            Rgb([v, (f32::from(v) * 0.8) as u8, (f32::from(v) * 0.6) as u8])
        }
    });
    bg.save(dir.join("bg.png")).unwrap();
    let mut comp = bg.clone();
    let mut mask = image::GrayImage::new(128, 96);
    for y in box_rows {
        for x in box_cols.clone() {
            comp.put_pixel(x, y, Rgb([90, 110, 160]));
            mask.put_pixel(x, y, image::Luma([255]));
        }
    }
    comp.save(dir.join("composite.png")).unwrap();
    mask.save(dir.join("mask.png")).unwrap();
}

fn harmonize_with(dir: &Path, out: &str, extra: &[&str]) -> Output {
    let mut args = vec![
        "harmonize".to_owned(),
        "--bg".into(),
        s(&dir.join("bg.png")).into(),
        "--composite".into(),
        s(&dir.join("composite.png")).into(),
        "--mask".into(),
        s(&dir.join("mask.png")).into(),
        "--out".into(),
        s(&dir.join(out)).into(),
        "--reshade".into(),
        "none".into(),
    ];
    if !extra.contains(&"--light") {
        args.extend(["--light".to_owned(), "-0.8,0.55,0.25".to_owned()]);
    }
    args.extend(extra.iter().map(|a| (*a).to_owned()));
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    relight(&refs)
}

#[test]
fn the_shadow_changes_only_pixels_its_matte_covers() {
    let dir = tempfile::tempdir().unwrap();
    room(dir.path(), 50..80, 50..74);
    let layers = dir.path().join("layers");
    let run = harmonize_with(dir.path(), "on.png", &["--layers", s(&layers)]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let input = image::open(dir.path().join("composite.png"))
        .unwrap()
        .to_rgb8();
    let mask = image::open(dir.path().join("mask.png")).unwrap().to_luma8();
    let on = image::open(dir.path().join("on.png")).unwrap().to_rgb8();
    let matte = image::open(layers.join("shadow.png")).unwrap().to_luma16();
    assert_eq!(matte.dimensions(), input.dimensions());
    let (mut darker, mut right, mut left) = (0, 0u64, 0u64);
    for (x, y, p) in input.enumerate_pixels() {
        if mask.get_pixel(x, y).0[0] > 0 {
            continue;
        }
        let m = matte.get_pixel(x, y).0[0];
        if m == 0 {
            assert_eq!(
                p,
                on.get_pixel(x, y),
                "({x}, {y}) outside mask and matte changed"
            );
        } else if on.get_pixel(x, y).0[1] < p.0[1] {
            darker += 1;
        }
        if (76..80).contains(&y) {
            if x > 74 {
                right += u64::from(m);
            } else if x < 50 {
                left += u64::from(m);
            }
        }
    }
    assert!(darker > 50, "only {darker} shadow pixels darker");
    assert!(
        right > 4 * left.max(1),
        "light from the left: shadow right {right} vs left {left}"
    );
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(layers.join("layers.json")).unwrap())
            .unwrap();
    assert!(info["shadow_rect"].is_object(), "{info}");
    assert!(layers.join("shadow.exr").exists());

    // --shadow off: the old invariant, exactly.
    let run = harmonize_with(dir.path(), "off.png", &["--shadow", "off"]);
    assert!(run.status.success());
    let off = image::open(dir.path().join("off.png")).unwrap().to_rgb8();
    for (x, y, p) in input.enumerate_pixels() {
        if mask.get_pixel(x, y).0[0] == 0 {
            assert_eq!(
                p,
                off.get_pixel(x, y),
                "({x}, {y}) changed with --shadow off"
            );
        }
    }
}

#[test]
fn an_object_over_the_wall_casts_no_shadow_unless_forced() {
    let dir = tempfile::tempdir().unwrap();
    // Hanging on the wall, well above the floor.
    room(dir.path(), 6..26, 50..74);
    let layers = dir.path().join("layers");
    let run = harmonize_with(dir.path(), "auto.png", &["--layers", s(&layers)]);
    let err = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(run.status.success(), "{err}");
    assert!(err.contains("no floor under the object"), "{err}");
    let matte = image::open(layers.join("shadow.png")).unwrap().to_luma16();
    assert!(matte.as_raw().iter().all(|&v| v == 0));
    let run = harmonize_with(
        dir.path(),
        "on.png",
        &["--shadow", "on", "--layers", s(&layers)],
    );
    assert!(run.status.success());
    let matte = image::open(layers.join("shadow.png")).unwrap().to_luma16();
    assert!(
        matte.as_raw().iter().any(|&v| v > 0),
        "forced: a shadow on an assumed floor"
    );
}

#[test]
fn an_object_touching_the_frame_edges_still_gets_its_shadow() {
    let dir = tempfile::tempdir().unwrap();
    // Bottom-left corner: cut off by the frame on two sides.
    room(dir.path(), 60..96, 0..30);
    for light in ["-0.8,0.55,0.25", "0.8,0.55,0.25", "0,0.3,0.95", "0,1,0"] {
        let run = harmonize_with(
            dir.path(),
            "edge.png",
            &["--shadow", "on", "--light", light],
        );
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{light}: {err}");
        assert!(!err.contains("panicked"));
        let out = image::open(dir.path().join("edge.png")).unwrap();
        assert_eq!((out.width(), out.height()), (128, 96));
    }
}

#[test]
fn bad_shadow_flags_are_usage_errors() {
    let dir = tempfile::tempdir().unwrap();
    room(dir.path(), 50..80, 50..74);
    for bad in [
        &["--shadow", "maybe"][..],
        &["--shadow-opacity", "1.5"],
        &["--shadow-softness", "-1"],
        &["--shadow-softness", "nan"],
    ] {
        let run = harmonize_with(dir.path(), "x.png", bad);
        assert_eq!(run.status.code(), Some(2), "{bad:?}");
    }
    assert!(!dir.path().join("x.png").exists());
}

/// With the learned layers the automatic albedo edit leaves the object's
/// albedo as it is unless parts are named (`--albedo-parts`); a part that
/// does not exist is a usage error and writes nothing.
#[test]
fn albedo_parts_name_what_the_automatic_edit_changes() {
    let dir = tempfile::tempdir().unwrap();
    room(dir.path(), 50..80, 50..74);
    let out = |name: &str, extra: &[&str]| {
        let run = harmonize_with(dir.path(), name, extra);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        image::open(dir.path().join(name)).unwrap().to_rgb8()
    };
    let default = out("default.png", &[]);
    assert!(default == out("none.png", &["--albedo-parts", "none"]));
    assert!(default == out("off.png", &["--no-albedo"]));
    // The blue box in a warm room: matched to its surroundings, it moves.
    assert!(default != out("all.png", &["--albedo-parts", "all"]));
    let bad = harmonize_with(dir.path(), "x.png", &["--albedo-parts", "exposure,hue"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("\"hue\""));
    assert!(!dir.path().join("x.png").exists());
}

#[test]
fn shadow_tip_sets_the_light_from_where_the_shadow_falls() {
    let dir = tempfile::tempdir().unwrap();
    room(dir.path(), 50..80, 50..74);
    let light_of = |tip: &str| {
        let json = dir.path().join("l.json");
        let run = relight(&[
            "harmonize",
            "--bg",
            s(&dir.path().join("bg.png")),
            "--composite",
            s(&dir.path().join("composite.png")),
            "--mask",
            s(&dir.path().join("mask.png")),
            "--out",
            s(&dir.path().join("tip.png")),
            "--reshade",
            "none",
            "--shadow-tip",
            tip,
            "--light-json",
            s(&json),
        ]);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
        v["direction"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect::<Vec<_>>()
    };
    // Shadow to the right: light from the left, and vice versa; a short shadow: a high light.
    let right = light_of("1.5,0");
    assert!(right[0] < -0.5, "{right:?}");
    let left = light_of("-1.5,0");
    assert!(left[0] > 0.5, "{left:?}");
    let short = light_of("0.2,0");
    assert!(short[1] > right[1], "{short:?} vs {right:?}");
    // Toward the camera (below the foot) the light is behind the object; away, in front.
    let toward = light_of("0.3,0.8");
    assert!(toward[2] < -0.1 && toward[0] < 0.0, "{toward:?}");
    let away = light_of("0.3,-0.8");
    assert!(away[2] > 0.1, "{away:?}");
    let both = relight(&["harmonize", "--shadow-tip", "1,0", "--light", "1,1,1"]);
    assert_eq!(both.status.code(), Some(2));
}

/// `--fine-shading` takes a share in [0, 1]: anything else is a usage error
/// that writes nothing; a share changes only the object (the outside stays
/// byte-identical with the shadow off).
#[test]
fn fine_shading_is_a_share_and_changes_only_the_object() {
    let dir = tempfile::tempdir().unwrap();
    room(dir.path(), 50..80, 50..74);
    for bad in ["1.5", "-0.1", "nan"] {
        let run = harmonize_with(dir.path(), "x.png", &["--fine-shading", bad]);
        assert_eq!(run.status.code(), Some(2), "{bad}");
    }
    assert!(!dir.path().join("x.png").exists());
    let out = |name: &str, share: &str| {
        let run = harmonize_with(
            dir.path(),
            name,
            &["--fine-shading", share, "--shadow", "off"],
        );
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        image::open(dir.path().join(name)).unwrap().to_rgb8()
    };
    let (none, all) = (out("none.png", "0"), out("all.png", "1"));
    let mask = image::open(dir.path().join("mask.png")).unwrap().to_luma8();
    for ((a, b), m) in none.pixels().zip(all.pixels()).zip(mask.pixels()) {
        if m[0] == 0 {
            assert_eq!(a, b);
        }
    }
}
