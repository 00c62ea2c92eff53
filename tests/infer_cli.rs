//! The inference layer through the `relight` binary: model flags on every
//! command, fallbacks with warnings, `relight models`, and the same models
//! on both backends (the backend is process-global, so each run is a process).
//!
//! The ONNX Runtime tests need its library (`pip install onnxruntime`, found
//! through `$VIRTUAL_ENV`, `~/.local`, the system prefixes or
//! `ORT_DYLIB_PATH`); without it they print `SKIPPED` and pass, unless
//! `RELIGHT_REQUIRE_ORT=1` (set by `.ci/run` after installing it).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use image::{GrayImage, Luma, Rgb, RgbImage};

fn relight(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_relight"))
        .args(args)
        .output()
        .unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/models")
        .join(name)
}

/// Input channels of the shipped re-shading model (nine + `light_set`).
const SHIPPED_INPUTS: usize = 10;

/// The shipped re-shading model (`assets/models/reshade.onnx`).
fn shipped_reshader() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/reshade.onnx")
}

/// The largest per-channel difference between two 8-bit images, in codes.
fn max_code_difference(a: &RgbImage, b: &RgbImage) -> i32 {
    a.pixels()
        .zip(b.pixels())
        .flat_map(|(p, q)| (0..3).map(move |c| (i32::from(p.0[c]) - i32::from(q.0[c])).abs()))
        .max()
        .unwrap_or(0)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// bg, composite (a flat square pasted in) and mask, 80x60.
fn scene(dir: &Path) -> [PathBuf; 3] {
    let bg = RgbImage::from_fn(80, 60, |x, y| {
        let v = (190.0 - x as f32 * 1.1 + (y % 6) as f32) as u8;
        Rgb([v, (f32::from(v) * 0.9) as u8, (f32::from(v) * 0.8) as u8])
    });
    let mut comp = bg.clone();
    let mut mask = GrayImage::new(80, 60);
    for y in 18..42 {
        for x in 28..52 {
            comp.put_pixel(x, y, Rgb([120, 140, 160]));
            mask.put_pixel(x, y, Luma([255]));
        }
    }
    let paths = [
        dir.join("bg.png"),
        dir.join("composite.png"),
        dir.join("mask.png"),
    ];
    bg.save(&paths[0]).unwrap();
    comp.save(&paths[1]).unwrap();
    mask.save(&paths[2]).unwrap();
    paths
}

fn harmonize(dir: &Path, extra: &[&str], out: &str) -> Output {
    harmonize_with(dir, extra, &[], out)
}

/// `relight GLOBAL... harmonize --bg .. --composite .. --mask .. --out OUT AFTER...`.
fn harmonize_with(dir: &Path, global: &[&str], after: &[&str], out: &str) -> Output {
    let [bg, comp, mask] = scene(dir);
    let out = dir.join(out);
    let mut args: Vec<&str> = global.to_vec();
    args.extend([
        "harmonize",
        "--bg",
        s(&bg),
        "--composite",
        s(&comp),
        "--mask",
        s(&mask),
        "--out",
        s(&out),
    ]);
    args.extend_from_slice(after);
    relight(&args)
}

#[test]
fn a_model_in_the_reshade_slot_runs_in_the_pipeline() {
    let dir = tempfile::tempdir().unwrap();
    let model = fixture("reshade_identity.onnx");
    let plain = harmonize_with(dir.path(), &[], &["--reshade", "none"], "plain.png");
    assert!(plain.status.success(), "{}", stderr(&plain));
    let m = format!("reshade={}", s(&model));
    let with = harmonize(
        dir.path(),
        &["--backend", "tract", "--model", &m, "-v"],
        "model.png",
    );
    assert!(with.status.success(), "{}", stderr(&with));
    let err = stderr(&with);
    assert!(!err.contains("warning"), "{err}");
    assert!(
        err.contains("reshade_identity.onnx") && err.contains("tract"),
        "{err}"
    );
    // The identity network passes the Lambertian shading through: same image (8-bit rounding aside).
    let a = image::open(dir.path().join("plain.png")).unwrap().to_rgb8();
    let b = image::open(dir.path().join("model.png")).unwrap().to_rgb8();
    let worst = max_code_difference(&a, &b);
    assert!(worst <= 1, "worst difference {worst}");
}

#[test]
fn bad_models_fall_back_with_a_warning_and_the_job_succeeds() {
    let dir = tempfile::tempdir().unwrap();
    let corrupt = dir.path().join("corrupt.onnx");
    std::fs::write(&corrupt, b"not an onnx model at all").unwrap();
    let wrong = fixture("wrong_channels.onnx");
    let nan = fixture("reshade_nan.onnx");
    let cases = [
        (format!("reshade={}", s(&corrupt)), "corrupt.onnx"),
        (format!("reshade={}", s(&wrong)), "[1, 9 or 10, H, W]"),
        (format!("reshade={}", s(&nan)), "NaN"),
        (format!("normals={}", s(dir.path())), "folder"),
        (
            format!("depth={}", s(&dir.path().join("missing.onnx"))),
            "not found",
        ),
        (format!("intrinsic={}", s(&corrupt)), "corrupt.onnx"),
        (format!("albedo={}", s(&wrong)), "[1, 4, H, W]"),
    ];
    for (i, (flag, expect)) in cases.iter().enumerate() {
        let o = harmonize(
            dir.path(),
            &["--backend", "tract", "--model", flag],
            &format!("o{i}.png"),
        );
        let err = stderr(&o);
        assert!(o.status.success(), "{flag}: {err}");
        assert!(dir.path().join(format!("o{i}.png")).is_file());
        assert!(
            err.contains("relight: warning:") && err.contains(expect),
            "{flag}: {err}"
        );
        assert!(err.contains("built-in"), "{flag}: {err}");
    }
}

#[test]
fn model_flags_are_checked_as_usage() {
    assert_eq!(
        relight(&["--model", "shading=x.onnx", "models"])
            .status
            .code(),
        Some(2)
    );
    assert_eq!(
        relight(&["--model", "reshade", "models"]).status.code(),
        Some(2)
    );
    assert_eq!(
        relight(&["--backend", "cuda", "models"]).status.code(),
        Some(2)
    );
    // Global flags work after the subcommand too.
    let o = relight(&["models", "--backend", "tract"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn config_file_selects_models_and_errors_name_it() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("config.toml");
    std::fs::copy(fixture("normals_opencv.onnx"), dir.path().join("n.onnx")).unwrap();
    std::fs::write(
        &cfg,
        "backend = \"tract\"\n[models.normals]\npath = \"n.onnx\"\nconvention = \"opencv\"\n",
    )
    .unwrap();
    let o = relight(&["--config", s(&cfg), "models"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains("normals: model") && out.contains("n.onnx"),
        "{out}"
    );
    assert!(out.contains("fits the contract"), "{out}");
    std::fs::write(&cfg, "[models.normals]\nconvetion = \"opencv\"\n").unwrap();
    let o = relight(&["--config", s(&cfg), "models"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("config.toml") && stderr(&o).contains("convetion"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn models_lists_slots_contracts_and_benchmarks() {
    let o = relight(&["--backend", "tract", "models"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("backend: tract"), "{out}");
    assert!(out.contains("albedo: built-in"), "{out}");
    assert!(
        out.contains(&format!(
            "depth: model {}",
            relight::infer::builtin::DEPTH_NAME
        )),
        "{out}"
    );
    assert!(
        out.contains(&format!(
            "normals: model {}",
            relight::infer::builtin::NORMALS_NAME
        )),
        "{out}"
    );
    assert!(
        out.contains(&format!(
            "intrinsic: model {}",
            relight::infer::builtin::INTRINSIC_NAME
        )),
        "{out}"
    );
    let reshade = if relight::infer::builtin::RESHADE_BY_DEFAULT {
        format!("reshade: model {}", relight::infer::builtin::RESHADE_NAME)
    } else {
        "reshade: built-in".to_owned()
    };
    assert!(out.contains(&reshade), "{out}");
    let m = format!("reshade={}", s(&fixture("reshade_conv.onnx")));
    let o = relight(&[
        "--backend",
        "tract",
        "--model",
        &m,
        "models",
        "--bench",
        "--repeats",
        "1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("input:  input float32 [1, 9, ?, ?]"), "{out}");
    assert!(
        out.contains("output: inv_shading float32 [1, 1, ?, ?]"),
        "{out}"
    );
    assert!(
        out.contains("256x256") && out.contains("512x512") && out.contains("1024x1024"),
        "{out}"
    );
    let odd = format!("reshade={}", s(&fixture("reshade_skip_odd.onnx")));
    let o = relight(&["--backend", "tract", "--model", &odd, "models"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains("status: ok") && out.contains("plans each input size"),
        "{out}"
    );
    let o = relight(&["--backend", "tract", "--model", &m, "models"]);
    assert!(
        !stdout(&o).contains("plans each input size"),
        "{}",
        stdout(&o)
    );
    let w = format!("reshade={}", s(&fixture("wrong_channels.onnx")));
    let o = relight(&["--backend", "tract", "--model", &w, "models"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stdout(&o).contains("NOT USED"), "{}", stdout(&o));
}

/// A deterministic input `[1, c, h, w]` written as .npy.
fn npy_input(dir: &Path, c: usize, h: usize, w: usize) -> PathBuf {
    let data: Vec<f32> = (0..c * h * w)
        .map(|i| 0.5 + 0.45 * ((i as f32) * 0.37).sin())
        .collect();
    let p = dir.join(format!("in{c}.npy"));
    relight::export::save_npy(&data, &[1, c, h, w], &p).unwrap();
    p
}

fn run_npy(backend: &str, model: &Path, input: &Path, out: &Path) -> Output {
    relight(&[
        "--backend",
        backend,
        "infer-npy",
        "--onnx",
        s(model),
        "--input",
        s(input),
        "--output",
        s(out),
    ])
}

/// Names a test that did not run, straight to stderr (not captured by the
/// test harness, so it shows in `cargo test` output).
fn skipped(what: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "SKIPPED {what}");
}

/// Whether ONNX Runtime is loadable here; prints the skip notice when not.
fn onnxruntime_available(test: &str) -> bool {
    let o = relight(&["--backend", "onnxruntime", "models"]);
    if stdout(&o).contains("backend: ONNX Runtime") {
        return true;
    }
    assert!(
        std::env::var("RELIGHT_REQUIRE_ORT").map_or(true, |v| v != "1"),
        "RELIGHT_REQUIRE_ORT=1 but ONNX Runtime was not found: {}",
        stdout(&o)
    );
    skipped(&format!(
        "{test}: ONNX Runtime not found (pip install onnxruntime, or set ORT_DYLIB_PATH)"
    ));
    false
}

#[test]
fn both_backends_agree_on_every_fixture() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("reshade_affine.onnx", 9),
        ("reshade_identity.onnx", 9),
        ("reshade_conv.onnx", 9),
        ("reshade_light_set.onnx", 10),
        // tract plans this one per size only (src/infer/tract.rs).
        ("reshade_skip_odd.onnx", 9),
        ("normals_opencv.onnx", 3),
        ("intrinsic_half.onnx", 3),
        ("depth_mean.onnx", 3),
        ("albedo_params.onnx", 4),
        ("wrong_channels.onnx", 3),
        ("reshade.onnx (shipped)", SHIPPED_INPUTS),
    ];
    let have_ort = onnxruntime_available("both_backends_agree_on_every_fixture");
    for (name, c) in cases {
        let model = if name.ends_with("(shipped)") {
            shipped_reshader()
        } else {
            fixture(name)
        };
        let input = npy_input(dir.path(), c, 64, 96);
        let stem = name.replace([' ', '(', ')'], "_");
        let t = dir.path().join(format!("{stem}.tract.npy"));
        let o = run_npy("tract", &model, &input, &t);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        assert!(stderr(&o).contains("backend: tract"));
        let (ts, tv) = relight::infer::npy::load_npy(&t).unwrap();
        if !have_ort {
            continue;
        }
        let r = t.with_extension("ort.npy");
        let o = run_npy("onnxruntime", &model, &input, &r);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("backend: ONNX Runtime"),
            "{}",
            stderr(&o)
        );
        let (rs, rv) = relight::infer::npy::load_npy(&r).unwrap();
        assert_eq!(ts, rs, "{name}: shapes");
        let worst = tv
            .iter()
            .zip(&rv)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst <= 1e-4, "{name}: backends differ by {worst}");
    }
}

#[test]
fn onnxruntime_runs_the_pipeline_with_a_model() {
    if !onnxruntime_available("onnxruntime_runs_the_pipeline_with_a_model") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let m = format!("reshade={}", s(&fixture("reshade_conv.onnx")));
    let o = harmonize(
        dir.path(),
        &["--backend", "onnxruntime", "--model", &m, "-v"],
        "o.png",
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("inference: ONNX Runtime"),
        "{}",
        stderr(&o)
    );
    assert!(!stderr(&o).contains("warning"), "{}", stderr(&o));
}

/// `relight` with ONNX Runtime hidden: no venv, an empty home, a bad ORT_DYLIB_PATH.
fn without_onnxruntime(args: &[&str], home: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_relight"))
        .args(args)
        .env_remove("VIRTUAL_ENV")
        .env_remove("CONDA_PREFIX")
        .env("HOME", home)
        .env("XDG_CONFIG_HOME", home)
        .env("ORT_DYLIB_PATH", "/nonexistent/libonnxruntime.so")
        .output()
        .unwrap()
}

#[test]
fn onnxruntime_requested_but_missing_is_clear_and_jobs_still_succeed() {
    let dir = tempfile::tempdir().unwrap();
    let probe = without_onnxruntime(&["--backend", "onnxruntime", "models"], dir.path());
    if stdout(&probe).contains("backend: ONNX Runtime") {
        skipped("onnxruntime_requested_but_missing_is_clear_and_jobs_still_succeed: a system-wide ONNX Runtime was found");
        return;
    }
    let out = stdout(&probe);
    assert!(
        out.contains("backend: unavailable") && out.contains("/nonexistent/libonnxruntime.so"),
        "{out}"
    );
    let input = npy_input(dir.path(), 9, 32, 32);
    let o = without_onnxruntime(
        &[
            "--backend",
            "onnxruntime",
            "infer-npy",
            "--onnx",
            s(&fixture("reshade_conv.onnx")),
            "--input",
            s(&input),
            "--output",
            s(&dir.path().join("o.npy")),
        ],
        dir.path(),
    );
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("ONNX Runtime requested") && err.contains("pip install onnxruntime"),
        "{err}"
    );
    // auto falls back to tract silently.
    let o = without_onnxruntime(&["models"], dir.path());
    assert!(stdout(&o).contains("backend: tract"), "{}", stdout(&o));
}

#[test]
fn reshade_flag_selects_the_reshader_and_falls_back_on_a_bad_file() {
    let dir = tempfile::tempdir().unwrap();
    let model = fixture("reshade_identity.onnx");
    let missing = dir.path().join("missing.onnx");
    let run = |reshade: Option<&Path>, out: &str| {
        let after: Vec<&str> = reshade.map_or(Vec::new(), |p| vec!["--reshade", s(p)]);
        harmonize_with(dir.path(), &["--backend", "tract", "-v"], &after, out)
    };
    let default = run(None, "default.png");
    assert!(default.status.success(), "{}", stderr(&default));
    assert!(
        !stderr(&default).contains("warning"),
        "{}",
        stderr(&default)
    );
    let none = run(Some(Path::new("none")), "none.png");
    assert!(none.status.success(), "{}", stderr(&none));
    let with = run(Some(&model), "model.png");
    let err = stderr(&with);
    assert!(with.status.success(), "{err}");
    assert!(
        err.contains("reshade_identity.onnx") && !err.contains("warning"),
        "{err}"
    );
    let bad = run(Some(&missing), "bad.png");
    let err = stderr(&bad);
    assert!(bad.status.success(), "{err}");
    assert!(
        err.contains("relight: warning:") && err.contains("missing.onnx"),
        "{err}"
    );
}

#[test]
fn the_shipped_reshader_runs_on_both_backends() {
    let dir = tempfile::tempdir().unwrap();
    let name = relight::infer::builtin::RESHADE_NAME;
    let builtin = ["--reshade", "builtin"];
    let tract = harmonize_with(
        dir.path(),
        &["--backend", "tract", "-v"],
        &builtin,
        "tract.png",
    );
    let err = stderr(&tract);
    assert!(tract.status.success(), "{err}");
    assert!(err.contains(name) && !err.contains("warning"), "{err}");
    // It changes the shading: the result differs from the pass-through.
    let none = harmonize_with(dir.path(), &[], &["--reshade", "none"], "none.png");
    assert!(none.status.success(), "{}", stderr(&none));
    let a = image::open(dir.path().join("tract.png")).unwrap().to_rgb8();
    let b = image::open(dir.path().join("none.png")).unwrap().to_rgb8();
    assert_ne!(a, b, "the network left the Lambertian result unchanged");
    // The default is the network exactly when RESHADE_BY_DEFAULT says so.
    let default = harmonize(dir.path(), &["--backend", "tract", "-v"], "default.png");
    assert!(default.status.success(), "{}", stderr(&default));
    assert_eq!(
        stderr(&default).contains(name),
        relight::infer::builtin::RESHADE_BY_DEFAULT,
        "{}",
        stderr(&default)
    );
    if !onnxruntime_available("the_shipped_reshader_runs_on_both_backends") {
        return;
    }
    let ort = harmonize_with(
        dir.path(),
        &["--backend", "onnxruntime", "-v"],
        &builtin,
        "ort.png",
    );
    let err = stderr(&ort);
    assert!(ort.status.success(), "{err}");
    assert!(err.contains(name) && !err.contains("warning"), "{err}");
    let c = image::open(dir.path().join("ort.png")).unwrap().to_rgb8();
    let worst = max_code_difference(&a, &c);
    assert!(worst <= 1, "backends differ by {worst} codes");
}

#[test]
fn the_shipped_reshader_is_told_when_the_user_set_the_light() {
    // The estimated light, then the very same light given by hand: the
    // Lambertian shading is the same, only the network's light_set differs.
    let dir = tempfile::tempdir().unwrap();
    let light_json = dir.path().join("light.json");
    let estimated = harmonize_with(
        dir.path(),
        &["--backend", "tract"],
        &["--reshade", "builtin", "--light-json", s(&light_json)],
        "estimated.png",
    );
    assert!(estimated.status.success(), "{}", stderr(&estimated));
    let l: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&light_json).unwrap()).unwrap();
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    let strength = f(&l["strength"]);
    let d = &l["direction"];
    let vector = format!(
        "{},{},{}",
        f(&d[0]) * strength,
        f(&d[1]) * strength,
        f(&d[2]) * strength
    );
    let ambient = f(&l["ambient"]).to_string();
    let given = ["--light", vector.as_str(), "--ambient", ambient.as_str()];
    let run = |reshade: &str, out: &str| {
        let mut after = vec!["--reshade", reshade];
        after.extend(given);
        let o = harmonize_with(dir.path(), &["--backend", "tract"], &after, out);
        assert!(o.status.success(), "{}", stderr(&o));
        image::open(dir.path().join(out)).unwrap().to_rgb8()
    };
    let image = |name: &str| image::open(dir.path().join(name)).unwrap().to_rgb8();
    // Without the network, giving the estimate by hand changes nothing.
    let none = harmonize_with(
        dir.path(),
        &["--backend", "tract"],
        &["--reshade", "none"],
        "none.png",
    );
    assert!(none.status.success(), "{}", stderr(&none));
    assert!(max_code_difference(&image("none.png"), &run("none", "none_set.png")) <= 1);
    // With it, the user's light is refined differently from the estimate.
    let set = run("builtin", "set.png");
    assert!(
        max_code_difference(&image("estimated.png"), &set) > 1,
        "light_set did not reach the shipped network"
    );
}

#[test]
fn the_shipped_normals_network_is_the_default_and_classical_is_selectable() {
    let dir = tempfile::tempdir().unwrap();
    let name = relight::infer::builtin::NORMALS_NAME;
    let learned = harmonize(dir.path(), &["--backend", "tract", "-v"], "learned.png");
    let err = stderr(&learned);
    assert!(learned.status.success(), "{err}");
    assert!(err.contains(name) && !err.contains("warning"), "{err}");
    let classical = harmonize(
        dir.path(),
        &["--backend", "tract", "-v", "--model", "normals=classical"],
        "classical.png",
    );
    let err = stderr(&classical);
    assert!(classical.status.success(), "{err}");
    assert!(!err.contains(name) && !err.contains("warning"), "{err}");
    // Different normals, different relit object.
    let a = image::open(dir.path().join("learned.png"))
        .unwrap()
        .to_rgb8();
    let b = image::open(dir.path().join("classical.png"))
        .unwrap()
        .to_rgb8();
    assert_ne!(a, b, "the learned normals changed nothing");
    // `relight models` names the shipped model in the normals slot.
    let out = relight(&["--backend", "tract", "models"]);
    let text = stdout(&out);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(text.contains(&format!("normals: model {name}")), "{text}");
    assert!(text.contains("input:  input float32 [1, 4, "), "{text}");
    // `classical` wins over normals derived from a depth model, too.
    let cfg = dir.path().join("config.toml");
    std::fs::write(
        &cfg,
        format!(
            "[models.depth]\npath = \"{}\"\nnormals_from_depth = true\n",
            s(&fixture("depth_mean.onnx"))
        ),
    )
    .unwrap();
    for (flag, depth_normals) in [("normals=classical", false), ("normals=builtin", true)] {
        let out = relight(&[
            "--backend",
            "tract",
            "--config",
            s(&cfg),
            "--model",
            flag,
            "models",
        ]);
        let text = stdout(&out);
        assert!(out.status.success(), "{}", stderr(&out));
        let line = text
            .lines()
            .find(|l| l.starts_with("normals: "))
            .unwrap_or_default()
            .to_owned();
        assert_eq!(line.contains("depth"), depth_normals, "{flag}: {line}");
        assert!(!line.contains(name), "{flag}: {line}");
    }
}

#[test]
fn the_shipped_light_network_and_the_classical_fit_are_both_selectable() {
    let dir = tempfile::tempdir().unwrap();
    let [bg, _, _] = scene(dir.path());
    let name = relight::infer::builtin::LIGHT_NAME;
    let run = |extra: &[&str]| {
        let mut args = vec!["--backend", "tract", "-v"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["estimate-light", "--json", "--image", s(&bg)]);
        let o = relight(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let light: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
        (light, stderr(&o))
    };
    let (learned, err) = run(&["--model", "light=builtin"]);
    assert!(
        err.contains(&format!("light: onnx {name}")) && !err.contains("warning"),
        "{err}"
    );
    let (classical, err) = run(&["--model", "light=classical"]);
    assert!(err.contains("light: classical least-squares fit"), "{err}");
    assert!(!err.contains(name), "{err}");
    let (default, _) = run(&[]);
    assert_eq!(
        default == learned,
        relight::infer::builtin::LIGHT_BY_DEFAULT,
        "the default is the network exactly when LIGHT_BY_DEFAULT"
    );
    assert_ne!(
        learned["direction"], classical["direction"],
        "the learned light changed nothing"
    );
    let out = relight(&["--backend", "tract", "--model", "light=builtin", "models"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stdout(&out).contains(&format!("light: model {name}")),
        "{}",
        stdout(&out)
    );
}

#[test]
fn the_shipped_depth_network_is_the_default_and_classical_is_selectable() {
    let dir = tempfile::tempdir().unwrap();
    let name = relight::infer::builtin::DEPTH_NAME;
    let layers = |tag: &str| dir.path().join(format!("layers_{tag}"));
    let learned = harmonize_with(
        dir.path(),
        &["--backend", "tract", "-v"],
        &["--layers", s(&layers("learned"))],
        "learned.png",
    );
    let err = stderr(&learned);
    assert!(learned.status.success(), "{err}");
    assert!(err.contains(name) && !err.contains("warning"), "{err}");
    let classical = harmonize_with(
        dir.path(),
        &["--backend", "tract", "-v", "--model", "depth=classical"],
        &["--layers", s(&layers("classical"))],
        "classical.png",
    );
    let err = stderr(&classical);
    assert!(classical.status.success(), "{err}");
    assert!(!err.contains(name) && !err.contains("warning"), "{err}");
    // The object's depth layer differs between the two.
    let depth = |tag: &str| {
        image::open(layers(tag).join("depth.png"))
            .unwrap()
            .to_luma16()
    };
    assert_ne!(
        depth("learned"),
        depth("classical"),
        "the learned depth changed nothing"
    );
    // `relight models` names the shipped model in the depth slot, with its mask input.
    let out = relight(&["--backend", "tract", "models"]);
    let text = stdout(&out);
    assert!(out.status.success(), "{}", stderr(&out));
    let line = text
        .lines()
        .skip_while(|l| !l.starts_with("depth: "))
        .take(3)
        .collect::<Vec<_>>()
        .join("\n");
    assert!(line.contains(&format!("depth: model {name}")), "{text}");
    assert!(line.contains("input:  input float32 [1, 4, "), "{text}");
}
