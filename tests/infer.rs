//! The inference layer in-process, on the tract backend (one backend per
//! process: the ONNX Runtime comparisons spawn the binary, see
//! `tests/infer_cli.rs`). Every fixture comes from
//! `tests/fixtures/models/make_fixtures.py` and has a predictable output.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::Vec3;
use relight::buffer::{Normals, Plane, Rgb};
use relight::harmonize::AlbedoHarmonizer;
use relight::infer::adapters::albedo::OnnxHarmonizer;
use relight::infer::adapters::depth::OnnxDepth;
use relight::infer::adapters::intrinsic::OnnxIntrinsic;
use relight::infer::adapters::light::OnnxLight;
use relight::infer::adapters::normals::OnnxNormals;
use relight::infer::adapters::reshade::OnnxReshader;
use relight::infer::adapters::Runner;
use relight::infer::config::{Config, InputEncoding, SlotConfig};
use relight::infer::fallback::{Fallback, Warnings};
use relight::infer::tiling::Planar;
use relight::infer::{backend, build_stages, BackendChoice, BackendKind, Model, Slot};
use relight::intrinsic::IntrinsicEstimator;
use relight::light::{LightEstimator, LightOrigin};
use relight::normals::NormalsEstimator;
use relight::reshade::{NoReshade, ReshadeInput, Reshader};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/models")
        .join(name)
}

fn tract() {
    let info = backend::init(BackendChoice::Tract, None).unwrap();
    assert_eq!(info.kind, BackendKind::Tract);
}

fn runner(slot: Slot, name: &str, cfg: &SlotConfig) -> Runner {
    tract();
    Runner::load(slot, &fixture(name), cfg).unwrap()
}

/// A 50x30 object input: a lambertian ramp, normals toward the viewer.
struct Scene {
    mask: Plane,
    rgb: Rgb,
    lambertian: Plane,
    normals: Normals,
    depth: Plane,
}

fn scene(w: usize, h: usize) -> Scene {
    let lambertian = Plane::from_vec(
        w,
        h,
        (0..w * h)
            .map(|i| 0.05 + 1.5 * ((i % w) as f32 / w as f32) + 0.2 * ((i / w) as f32 / h as f32))
            .collect(),
    )
    .unwrap();
    Scene {
        mask: Plane::filled(w, h, 1.0),
        rgb: lambertian.map(|s| [0.5 * s, 0.4 * s, 0.3 * s]),
        lambertian,
        normals: Normals::filled(w, h, Vec3::Z),
        depth: Plane::filled(w, h, 0.5),
    }
}

impl Scene {
    fn input(&self) -> ReshadeInput<'_> {
        ReshadeInput {
            mask: &self.mask,
            rgb: &self.rgb,
            lambertian: &self.lambertian,
            normals: &self.normals,
            depth: &self.depth,
            origin: LightOrigin::Estimated,
        }
    }
}

#[test]
fn reshade_affine_gives_the_predicted_shading() {
    let r = reshader("reshade_affine.onnx");
    let sc = scene(50, 30);
    let out = r.reshade(&sc.input()).unwrap();
    assert_eq!((out.width, out.height), (50, 30));
    assert_refined(&out, &sc, |inv| 0.5 * inv + 0.25, "affine");
}

/// The fixture `name` as the re-shading slot's ONNX reshader, default settings.
fn reshader(name: &str) -> OnnxReshader {
    OnnxReshader::new(runner(Slot::Reshade, name, &SlotConfig::default()))
}

/// `out` is `1/x - 1` with `x = net(1/(1+S~))` at every pixel of `sc`.
fn assert_refined(out: &Plane, sc: &Scene, net: impl Fn(f32) -> f32, what: &str) {
    for (o, s) in out.data.iter().zip(&sc.lambertian.data) {
        let expect = 1.0 / net(1.0 / (1.0 + s)) - 1.0;
        assert!((o - expect).abs() < 1e-4, "{what}: {o} vs {expect}");
    }
}

#[test]
fn a_ten_input_reshader_is_told_where_the_light_came_from() {
    let r = reshader("reshade_light_set.onnx");
    let sc = scene(50, 30);
    for (origin, flag) in [(LightOrigin::Estimated, 0.0), (LightOrigin::Set, 1.0)] {
        let out = r
            .reshade(&ReshadeInput {
                origin,
                ..sc.input()
            })
            .unwrap();
        let what = format!("{origin:?}");
        assert_refined(&out, &sc, |inv| 0.5 * inv + 0.2 * flag + 0.1, &what);
    }
}

#[test]
fn reshade_at_a_capped_working_size_keeps_full_resolution_detail() {
    // The identity network at working size 32 on a 200x120 crop: the ratio
    // refined/lambertian is 1, so the full-resolution Lambertian comes back.
    let cfg = SlotConfig {
        size: Some(32),
        ..SlotConfig::default()
    };
    let r = OnnxReshader::new(runner(Slot::Reshade, "reshade_identity.onnx", &cfg));
    let sc = scene(200, 120);
    let out = r.reshade(&sc.input()).unwrap();
    assert_eq!((out.width, out.height), (200, 120));
    let worst = out
        .data
        .iter()
        .zip(&sc.lambertian.data)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-3, "worst {worst}");
}

#[test]
fn tiled_and_whole_runs_agree() {
    let whole = runner(Slot::Reshade, "reshade_conv.onnx", &SlotConfig::default());
    let tiled = runner(
        Slot::Reshade,
        "reshade_conv.onnx",
        &SlotConfig {
            tile: Some(64),
            overlap: Some(16),
            ..SlotConfig::default()
        },
    );
    let sc = scene(150, 90);
    let a = OnnxReshader::new(whole).reshade(&sc.input()).unwrap();
    let b = OnnxReshader::new(tiled).reshade(&sc.input()).unwrap();
    let diffs: Vec<f32> = a
        .data
        .iter()
        .zip(&b.data)
        .map(|(x, y)| (x - y).abs())
        .collect();
    let mean = diffs.iter().sum::<f32>() / diffs.len() as f32;
    let max = diffs.iter().copied().fold(0.0, f32::max);
    // Seams: pixels next to a tile edge see replicated padding, weighted
    // lightly by the cross-fade; everywhere else the tiles agree.
    assert!(mean < 1e-3 && max < 0.25, "mean {mean} max {max}");
}

#[test]
fn normals_in_opencv_axes_are_converted() {
    let cfg = SlotConfig {
        convention: Some(relight::infer::config::NormalsConvention::Opencv),
        ..SlotConfig::default()
    };
    let n = OnnxNormals::new(runner(Slot::Normals, "normals_opencv.onnx", &cfg), &cfg);
    let img = Rgb::filled(45, 20, [0.3, 0.5, 0.7]);
    let out = n.scene_normals(&img, &Plane::filled(45, 20, 1.0)).unwrap();
    assert_eq!((out.width, out.height), (45, 20));
    for v in &out.data {
        assert!((*v - Vec3::new(0.48, -0.36, 0.8)).length() < 1e-4, "{v}");
    }
    let obj = n
        .object_normals(
            &img,
            &Plane::filled(45, 20, 1.0),
            &Plane::filled(45, 20, 1.0),
        )
        .unwrap();
    assert_eq!(obj, out);
}

/// A grey disc on a darker ground, 70x50 (not multiples of 32), and its mask.
fn grey_disc() -> (Rgb, Plane) {
    blob_on_ground(
        (70, 50),
        (35.0, 25.0),
        (18.0, 18.0),
        [0.1, 0.1, 0.12],
        |_| [0.5, 0.45, 0.4],
    )
}

/// A `size` image of `ground` with an ellipse (centre, radii) coloured by
/// `colour(x)`, and the ellipse's mask.
fn blob_on_ground(
    (w, h): (usize, usize),
    (cx, cy): (f32, f32),
    (rx, ry): (f32, f32),
    ground: [f32; 3],
    colour: impl Fn(usize) -> [f32; 3],
) -> (Rgb, Plane) {
    let mut img = Rgb::filled(w, h, ground);
    let mut mask = Plane::filled(w, h, 0.0);
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = ((x as f32 - cx) / rx, (y as f32 - cy) / ry);
            if dx * dx + dy * dy < 1.0 {
                img.set(x, y, colour(x));
                mask.set(x, y, 1.0);
            }
        }
    }
    (img, mask)
}

/// `im` mirrored left to right.
fn mirrored<T: Copy + Send + Sync>(im: &relight::buffer::Image<T>) -> relight::buffer::Image<T> {
    let mut m = im.clone();
    for row in m.data.chunks_exact_mut(im.width) {
        row.reverse();
    }
    m
}

/// The shipped normals network: loads on tract, fits the four-channel
/// contract, gives unit normals at the input's size, and reads the mask.
#[test]
fn the_shipped_normals_model_fits_its_contract_and_reads_the_mask() {
    use relight::infer::builtin;
    tract();
    let bytes = builtin::NORMALS_ONNX.expect("a normals model ships");
    let model = Model::from_bytes(bytes, Path::new(builtin::NORMALS_NAME)).unwrap();
    assert_eq!(
        relight::infer::slots::input_channels(Slot::Normals, &model),
        4
    );
    let cfg = SlotConfig {
        size: Some(builtin::NORMALS_SIZE),
        ..SlotConfig::default()
    };
    let runner = Runner::new(Slot::Normals, Arc::new(model), &cfg).unwrap();
    let n = OnnxNormals::new(runner, &cfg);
    let (img, mask) = grey_disc();
    let (w, h) = (img.width, img.height);
    let shading = Plane::filled(w, h, 1.0);
    let scene = n.scene_normals(&img, &shading).unwrap();
    let object = n.object_normals(&img, &shading, &mask).unwrap();
    for out in [&scene, &object] {
        assert_eq!((out.width, out.height), (w, h));
        assert!(out.data.iter().all(|v| (v.length() - 1.0).abs() < 1e-3));
    }
    assert_ne!(scene, object, "the mask channel changed nothing");
}

/// With the mirror average (the shipped network's default for object
/// crops), the normals of a mirrored crop are the mirror image of the
/// crop's, with x negated; without it the network is not that symmetric.
#[test]
fn mirror_averaged_object_normals_are_left_right_symmetric() {
    use relight::infer::builtin;
    tract();
    let bytes = builtin::NORMALS_ONNX.expect("a normals model ships");
    let model = Arc::new(Model::from_bytes(bytes, Path::new(builtin::NORMALS_NAME)).unwrap());
    let cfg = SlotConfig {
        size: Some(builtin::NORMALS_SIZE),
        ..SlotConfig::default()
    };
    // 96x64, a multiple of 32 and under the working size: no padding and no
    // resize, so the two passes see exactly mirrored inputs. The ellipse is
    // off-centre and shaded left to right, so the crop is not symmetric.
    let (w, h) = (96, 64);
    let (img, mask) = blob_on_ground((w, h), (40.0, 30.0), (30.0, 20.0), [0.3; 3], |x| {
        [0.4 + 0.004 * x as f32, 0.45, 0.4]
    });
    let (img_m, mask_m) = (mirrored(&img), mirrored(&mask));
    let shading = Plane::filled(w, h, 1.0);
    let asymmetry = |mirror_average: bool| {
        let runner = Runner::new(Slot::Normals, Arc::clone(&model), &cfg).unwrap();
        let n = OnnxNormals::new(runner, &cfg).with_mirror_average(mirror_average);
        let a = n.object_normals(&img, &shading, &mask).unwrap();
        let b = n.object_normals(&img_m, &shading, &mask_m).unwrap();
        let mut worst = 0.0f32;
        for y in 0..h {
            for x in 0..w {
                let (p, q) = (a.get(x, y), b.get(w - 1 - x, y));
                worst = worst.max((p - Vec3::new(-q.x, q.y, q.z)).length());
            }
        }
        worst
    };
    let (with, without) = (asymmetry(true), asymmetry(false));
    assert!(with < 1e-4, "{with}");
    assert!(without > 1e-3, "{without}");
}

/// The shipped depth network: loads on tract, fits the four-channel
/// contract, gives \[0,1\] depth at the input's size, and reads the mask.
#[test]
fn the_shipped_depth_model_fits_its_contract_and_reads_the_mask() {
    use relight::depth::DepthEstimator;
    use relight::infer::builtin;
    tract();
    let bytes = builtin::DEPTH_ONNX.expect("a depth model ships");
    let model = Model::from_bytes(bytes, Path::new(builtin::DEPTH_NAME)).unwrap();
    assert_eq!(
        relight::infer::slots::input_channels(Slot::Depth, &model),
        4
    );
    let cfg = SlotConfig {
        size: Some(builtin::DEPTH_SIZE),
        ..SlotConfig::default()
    };
    let runner = Runner::new(Slot::Depth, Arc::new(model), &cfg).unwrap();
    let d = OnnxDepth::new(runner, &cfg);
    let (img, mask) = grey_disc();
    let (w, h) = (img.width, img.height);
    let normals = Normals::filled(w, h, Vec3::Z);
    let scene = d.depth(&img, &normals, &Plane::filled(w, h, 0.0)).unwrap();
    let object = d.depth(&img, &normals, &mask).unwrap();
    for out in [&scene, &object] {
        assert_eq!((out.width, out.height), (w, h));
        assert!(out.data.iter().all(|v| (0.0..=1.0).contains(v)));
    }
    assert_ne!(scene, object, "the mask channel changed nothing");
}

/// The shipped light network: loads on tract, fits the four-channel
/// contract, and reads a unit direction that follows the image (mirroring a
/// lopsided scene moves the light to the other side).
#[test]
fn the_shipped_light_model_fits_its_contract_and_reads_the_image() {
    use relight::infer::builtin;
    tract();
    let bytes = builtin::LIGHT_ONNX.expect("a light model ships");
    let model = Model::from_bytes(bytes, Path::new(builtin::LIGHT_NAME)).unwrap();
    assert_eq!(
        relight::infer::slots::input_channels(Slot::Light, &model),
        4
    );
    let cfg = SlotConfig {
        size: Some(builtin::LIGHT_SIZE),
        ..SlotConfig::default()
    };
    let l = OnnxLight::new(Runner::new(Slot::Light, Arc::new(model), &cfg).unwrap());
    let (img, _) = grey_disc();
    let d = l.direction(&img).unwrap();
    assert!((d.length() - 1.0).abs() < 1e-4, "{d}");
    // Bright on the left, dark on the right, and its mirror image.
    let (w, h) = (240, 160);
    let ramp = |flip: bool| {
        let mut im = Rgb::filled(w, h, [0.0; 3]);
        for y in 0..h {
            for x in 0..w {
                let u = if flip { w - 1 - x } else { x } as f32 / w as f32;
                im.set(x, y, [0.8 - 0.7 * u; 3]);
            }
        }
        im
    };
    let (a, b) = (
        l.direction(&ramp(false)).unwrap(),
        l.direction(&ramp(true)).unwrap(),
    );
    assert!(
        (a - b).length() > 1e-3,
        "the image changed nothing: {a} {b}"
    );
}

#[test]
fn depth_is_normalised_disparity() {
    let cfg = SlotConfig {
        input: Some(InputEncoding::Linear),
        ..SlotConfig::default()
    };
    let d = OnnxDepth::new(runner(Slot::Depth, "depth_mean.onnx", &cfg), &cfg);
    // Brightness ramps left to right: disparity (mean of channels) too.
    let img = Rgb::from_vec(
        40,
        10,
        (0..400).map(|i| [(i % 40) as f32 / 39.0; 3]).collect(),
    )
    .unwrap();
    let out = d.predict(&img, None).unwrap();
    for x in 0..40 {
        let e = x as f32 / 39.0;
        assert!(
            (out.get(x, 5) - e).abs() < 1e-4,
            "x {x}: {} vs {e}",
            out.get(x, 5)
        );
    }
}

#[test]
fn intrinsic_inverse_shading_keeps_the_product() {
    let i = OnnxIntrinsic::new(
        runner(
            Slot::Intrinsic,
            "intrinsic_half.onnx",
            &SlotConfig::default(),
        ),
        &SlotConfig::default(),
    );
    let img = Rgb::from_vec(
        33,
        7,
        (0..231)
            .map(|k| [0.2, 0.1 + (k as f32) / 400.0, 0.6])
            .collect(),
    )
    .unwrap();
    let r = i.decompose(&img).unwrap();
    for (k, p) in img.data.iter().enumerate() {
        assert!((r.shading.data[k] - 1.0).abs() < 1e-5, "S = 1/0.5 - 1 = 1");
        for (a, v) in r.albedo.data[k].iter().zip(p) {
            assert!((a * r.shading.data[k] - v).abs() < 1e-6);
        }
    }
}

#[test]
fn albedo_parameters_become_the_edit() {
    let h = OnnxHarmonizer::new(runner(
        Slot::Albedo,
        "albedo_params.onnx",
        &SlotConfig::default(),
    ));
    let albedo = Rgb::filled(20, 20, [0.4, 0.3, 0.2]);
    let mut mask = Plane::filled(20, 20, 0.0);
    mask.set(10, 10, 1.0);
    let e = h.estimate(&albedo, &mask, 1.0).unwrap();
    assert!((e.exposure - 0.5).abs() < 1e-6);
    assert!((e.saturation - 1.2).abs() < 1e-5);
    assert!(e.white_balance[0] > e.white_balance[1] && e.white_balance[1] > e.white_balance[2]);
    let half = h.estimate(&albedo, &mask, 0.5).unwrap();
    assert!((half.exposure - 0.25).abs() < 1e-6);
}

/// A side wall (left third, facing right), a floor (middle, facing up) and a
/// back wall (right third, facing the viewer) lit by `s max(n . d, 0) + c`.
fn floor_and_wall(d: Vec3, s: f32, c: f32) -> (Normals, Plane) {
    let (w, h) = (66, 48);
    let mut n = Normals::filled(w, h, Vec3::Z);
    for y in 0..h {
        for x in 0..2 * w / 3 {
            n.set(
                x,
                y,
                if x < w / 3 {
                    Vec3::new(0.8, 0.0, 0.6)
                } else {
                    Vec3::Y
                },
            );
        }
    }
    let shading = n.map(|nn| s * nn.dot(d.normalize()).max(0.0) + c);
    (n, shading)
}

#[test]
fn a_light_model_gives_the_direction_and_the_fit_its_level() {
    let l = OnnxLight::new(runner(
        Slot::Light,
        "light_colour.onnx",
        &SlotConfig::default(),
    ));
    // [mean r - mean b, 0.5, 0.5] of the sRGB input: red is lit from the right.
    let red = Rgb::filled(300, 200, [0.6, 0.05, 0.0]);
    let d = l.direction(&red).unwrap();
    assert!((d.length() - 1.0).abs() < 1e-5);
    assert!(d.x > 0.5 && (d.y - d.z).abs() < 1e-5, "{d}");
    let blue = Rgb::filled(120, 260, [0.0, 0.05, 0.6]);
    assert!(l.direction(&blue).unwrap().x < -0.5);
    assert_eq!(l.input_size(300, 200), (192, 128));
    assert_eq!(l.input_size(120, 260), (96, 192));
    // Strength and ambient stay the least-squares fit's; the direction is the model's.
    let (n, shading) = floor_and_wall(Vec3::new(-0.3, 0.8, 0.5), 0.7, 0.2);
    let valid = Plane::filled(66, 48, 1.0);
    let img = Rgb::filled(66, 48, [0.6, 0.05, 0.0]);
    let fit = l.estimate(&img, &shading, &n, &valid).unwrap();
    let classical = relight::light::fit_light(&shading, &n, &valid).unwrap();
    assert!((fit.light.unit_direction() - d).length() < 1e-4);
    assert!((fit.light.strength() - classical.light.strength()).abs() < 1e-5);
    assert_eq!(fit.light.ambient, classical.light.ambient);
    assert!(fit.rms > classical.rms, "another direction explains less");
}

#[test]
fn a_light_model_that_fails_leaves_the_classical_fit_and_a_warning() {
    let mut cfg = Config {
        backend: Some(BackendChoice::Tract),
        ..Config::default()
    };
    cfg.set_model(Slot::Light, fixture("light_zero.onnx"));
    let setup = build_stages(&cfg, None);
    assert!(setup.stages.light.name().contains("light_zero.onnx"));
    let (n, shading) = floor_and_wall(Vec3::new(0.0, 0.6, 0.8), 0.7, 0.2);
    let valid = Plane::filled(66, 48, 1.0);
    let img = Rgb::filled(66, 48, [0.3; 3]);
    let fit = setup
        .stages
        .light
        .estimate(&img, &shading, &n, &valid)
        .unwrap();
    let classical = relight::light::fit_light(&shading, &n, &valid).unwrap();
    assert_eq!(fit.light, classical.light);
    let w = setup.warnings.snapshot();
    assert!(
        w.iter()
            .any(|m| m.contains("light_zero.onnx") && m.contains("zero")),
        "{w:?}"
    );
    // `classical` runs the fit without a model.
    let mut classical_cfg = Config::default();
    classical_cfg.set_model(Slot::Light, PathBuf::from("classical"));
    let c = build_stages(&classical_cfg, None);
    assert_eq!(c.stages.light.name(), "classical least-squares fit");
    assert!(c.slots[Slot::Light.index()].model_source.is_none());
}

#[test]
fn wrong_channels_name_the_file_and_the_contract() {
    tract();
    let e = Runner::load(
        Slot::Reshade,
        &fixture("wrong_channels.onnx"),
        &SlotConfig::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("wrong_channels.onnx"), "{e}");
    assert!(
        e.contains("[1, 3, ?, ?]") && e.contains("[1, 9 or 10, H, W]"),
        "{e}"
    );
}

#[test]
fn broken_model_files_are_clean_errors() {
    tract();
    let dir = tempfile::tempdir().unwrap();
    let garbage = dir.path().join("garbage.onnx");
    std::fs::write(
        &garbage,
        (0..5000u32)
            .map(|i| (i.wrapping_mul(2654435761) >> 24) as u8)
            .collect::<Vec<_>>(),
    )
    .unwrap();
    let truncated = dir.path().join("truncated.onnx");
    let good = std::fs::read(fixture("reshade_conv.onnx")).unwrap();
    std::fs::write(&truncated, &good[..good.len() / 2]).unwrap();
    let empty = dir.path().join("empty.onnx");
    std::fs::write(&empty, b"").unwrap();
    let text = dir.path().join("text.onnx");
    std::fs::write(&text, b"this is not a model\n").unwrap();
    let cases: Vec<(PathBuf, &str)> = vec![
        (garbage, "garbage.onnx"),
        (truncated, "truncated.onnx"),
        (empty, "empty"),
        (text, "text.onnx"),
        (dir.path().to_owned(), "folder"),
        (dir.path().join("missing.onnx"), "not found"),
    ];
    for (path, expect) in cases {
        let e = Model::load(&path).unwrap_err().to_string();
        assert!(e.contains(expect), "{}: {e}", path.display());
        assert!(e.ends_with(&path.display().to_string()), "path last: {e}");
    }
}

#[test]
fn nan_output_falls_back_with_a_warning() {
    let nan = reshader("reshade_nan.onnx");
    let warnings = Warnings::default();
    let primary: Arc<dyn Reshader> = Arc::new(nan);
    let f = Fallback::new(
        primary.clone(),
        Arc::new(NoReshade),
        "reshade",
        warnings.clone(),
    );
    let sc = scene(20, 10);
    // The adapter reports the NaNs...
    let e = primary.reshade(&sc.input()).unwrap_err().to_string();
    assert!(e.contains("NaN") && e.contains("reshade_nan.onnx"), "{e}");
    // ... and the stage falls back to the built-in.
    let out = f.reshade(&sc.input()).unwrap();
    assert_eq!(out, sc.lambertian);
    let w = warnings.drain();
    assert_eq!(w.len(), 1);
    assert!(
        w[0].contains("NaN") && w[0].contains("built-in"),
        "{}",
        w[0]
    );
}

#[test]
fn build_stages_uses_models_and_falls_back_on_bad_ones() {
    tract();
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.onnx");
    std::fs::write(&bad, b"\x08\x07garbage").unwrap();
    let mut cfg = Config {
        backend: Some(BackendChoice::Tract),
        ..Config::default()
    };
    cfg.set_model(Slot::Reshade, fixture("reshade_identity.onnx"));
    cfg.set_model(Slot::Normals, bad.clone());
    cfg.set_model(Slot::Depth, fixture("reshade_affine.onnx"));
    let setup = build_stages(&cfg, None);
    assert!(setup
        .stages
        .reshader
        .name()
        .contains("reshade_identity.onnx"));
    // The bad normals file leaves the slot's default: the shipped network.
    assert!(setup
        .stages
        .normals
        .name()
        .contains(relight::infer::builtin::NORMALS_NAME));
    let w = setup.warnings.snapshot();
    assert_eq!(w.len(), 2, "{w:?}");
    assert!(w
        .iter()
        .any(|m| m.contains("bad.onnx") && m.contains("built-in normals")));
    assert!(w
        .iter()
        .any(|m| m.contains("reshade_affine.onnx") && m.contains("[1, 3, H, W]")));
    let slots = &setup.slots;
    assert!(
        slots[Slot::Reshade.index()].model.is_some()
            && slots[Slot::Reshade.index()].error.is_none()
    );
    assert!(
        slots[Slot::Depth.index()].model.is_some() && slots[Slot::Depth.index()].error.is_some()
    );
    // Defaults: no warnings; no model but the shipped re-shader (when it is the default).
    let plain = build_stages(&Config::default(), None);
    assert!(plain.warnings.snapshot().is_empty());
    assert!(plain.slots[1].model.is_some() && plain.slots[1].error.is_none());
    // `classical` runs the classical estimator, without a model.
    let mut classical = Config::default();
    classical.set_model(Slot::Normals, PathBuf::from("classical"));
    let c = build_stages(&classical, None);
    assert_eq!(
        c.stages.normals.name(),
        relight::pipeline::Stages::default().normals.name()
    );
    assert!(c.slots[1].model_source.is_none());
    for s in &plain.slots {
        let shipped = (s.slot == Slot::Reshade && relight::infer::builtin::RESHADE_BY_DEFAULT)
            || (s.slot == Slot::Normals && relight::infer::builtin::NORMALS_ONNX.is_some())
            || (s.slot == Slot::Intrinsic && relight::infer::builtin::INTRINSIC_ONNX.is_some())
            || (s.slot == Slot::Depth && relight::infer::builtin::DEPTH_ONNX.is_some())
            || (s.slot == Slot::Light
                && relight::infer::builtin::LIGHT_ONNX.is_some()
                && relight::infer::builtin::LIGHT_BY_DEFAULT);
        assert_eq!(s.model_source.is_some(), shipped, "{:?}", s.slot);
    }
}

#[test]
fn runner_handles_sizes_that_are_not_multiples() {
    let r = runner(Slot::Reshade, "reshade_conv.onnx", &SlotConfig::default());
    for (w, h) in [(1, 1), (31, 33), (64, 32), (5, 90)] {
        let t = Planar::new(9, h, w, vec![0.5; 9 * w * h]).unwrap();
        let out = r.forward(&t).unwrap();
        assert_eq!((out.channels, out.height, out.width), (1, h, w));
    }
}

/// Models found by fuzzing (`fuzz/`, `onnx_model_tract`) on which tract's
/// parser panics: loading (and running) them gives an error, never a crash.
#[test]
fn fuzzed_models_that_panic_tract_are_errors() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "onnx") {
            let bytes = std::fs::read(&p).unwrap();
            // Before the fix this panicked inside tract-onnx's graph builder.
            if let Ok(loaded) = relight::infer::tract::TractModel::from_bytes(&bytes) {
                let _ = loaded.model.run(&vec![0.5; 3 * 32 * 32], &[1, 3, 32, 32]);
            }
            n += 1;
        }
    }
    assert!(n >= 3, "fixtures missing in {}", dir.display());
}
