//! Per-stage timings (DESIGN §2) on generated inputs: each stage at 1 MP, the
//! light fit at 512x384, and `harmonize` end to end on a 2000x1333 composite
//! (the shared real `cone_chair` composite when `../shared/examples` exists,
//! else a generated one), the object's shadow for one light on a 1 MP
//! composite, and the editor's per-drag-frame preview on a 1 MP crop (with
//! the `gui` feature). Run with `cargo bench --bench stages`.

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use glam::Vec3;
use relight::buffer::{Plane, Rect, Rgb};
use relight::color::Transfer;
use relight::depth::{DepthEstimator, NormalsIntegratedDepth};
use relight::harmonize::{apply_edit_image, estimate_edit};
use relight::intrinsic::{IntrinsicEstimator, RetinexDecomposer};
use relight::light::{fit_light, valid_pixels, Light, LightOverride};
use relight::normals::{ClassicalNormals, NormalsEstimator};
use relight::output::{apply_change, ObjectChange};
use relight::pipeline::{harmonize, no_progress, AlbedoMode, ObjectCrop, Options, Stages};
use relight::raster::Raster;
use relight::shading::lambertian_composite;

/// A textured, shaded test image with an elliptical object mask.
fn scene(w: usize, h: usize) -> (Rgb, Plane) {
    let mut img = Rgb::filled(w, h, [0.0; 3]);
    let mut mask = Plane::filled(w, h, 0.0);
    for y in 0..h {
        for x in 0..w {
            let (u, v) = (x as f32 / w as f32, y as f32 / h as f32);
            let checker = if ((x / 37) + (y / 29)) % 2 == 0 {
                0.8
            } else {
                0.4
            };
            let shade = 0.3 + 0.7 * (1.0 - u) * (0.5 + 0.5 * (v * 6.0).sin().abs());
            img.set(x, y, [checker * shade, 0.7 * checker * shade, 0.5 * shade]);
            let (dx, dy) = ((u - 0.5) / 0.2, (v - 0.55) / 0.3);
            if dx * dx + dy * dy < 1.0 {
                mask.set(x, y, 1.0);
            }
        }
    }
    (img, mask)
}

/// The test image at 1224x816 (1 MP) as an object crop covering the whole frame.
fn crop_1mp() -> ObjectCrop {
    let (w, h) = (1224, 816);
    let (image, mask) = scene(w, h);
    ObjectCrop {
        rect: Rect {
            x: 0,
            y: 0,
            width: w,
            height: h,
        },
        image,
        mask,
        fine_shading: None,
    }
}

fn stages_at_1mp(c: &mut Criterion) {
    let (w, h) = (1224, 816); // 1.0 MP
    let (img, mask) = scene(w, h);
    let mut g = c.benchmark_group("1MP");
    g.sample_size(10);
    let retinex = RetinexDecomposer::default();
    g.bench_function("intrinsic (Retinex)", |b| {
        b.iter(|| retinex.decompose(black_box(&img)))
    });
    let intr = retinex.decompose(&img).unwrap_or_else(|e| panic!("{e}"));
    let normals = ClassicalNormals::default();
    g.bench_function("scene normals", |b| {
        b.iter(|| normals.scene_normals(black_box(&img), &intr.shading))
    });
    g.bench_function("object normals", |b| {
        b.iter(|| normals.object_normals(black_box(&img), &intr.shading, &mask))
    });
    let n = normals
        .object_normals(&img, &intr.shading, &mask)
        .unwrap_or_else(|e| panic!("{e}"));
    g.bench_function("depth", |b| {
        b.iter(|| NormalsIntegratedDepth.depth(black_box(&img), &n, &mask))
    });
    let light = Light::new(Vec3::new(-0.5, 0.4, 0.7), 0.9, 0.2);
    g.bench_function("lambertian + composite", |b| {
        b.iter(|| lambertian_composite(black_box(&n), &light, &mask, &intr.shading))
    });
    let surround = mask.map(|a| 1.0 - a);
    g.bench_function("albedo harmonization", |b| {
        b.iter(|| {
            let e = estimate_edit(&intr.albedo, &mask, &intr.albedo, &surround, 0.5);
            apply_edit_image(black_box(&intr.albedo), &e)
        })
    });
    // Full-resolution output: 1 MP written from a 4x smaller working ratio.
    let raster = Raster::from_linear_u8(&img, Transfer::Srgb);
    let low = relight::resample::resize_rgb(&img, w / 2, h / 2);
    let ratio = Rgb::filled(w / 2, h / 2, [1.2, 1.0, 0.8]);
    let change = ObjectChange {
        rect: Rect {
            x: 0,
            y: 0,
            width: w,
            height: h,
        },
        ratio,
        original: low,
    };
    g.bench_function("full-res output (guided upsampling)", |b| {
        b.iter(|| {
            let mut r = raster.clone();
            apply_change(&mut r, &mask, &change, None, Transfer::Srgb);
            r
        })
    });
    g.finish();
}

fn light_fit(c: &mut Criterion) {
    let (w, h) = (512, 384);
    let (img, _) = scene(w, h);
    let retinex = RetinexDecomposer::default();
    let intr = retinex.decompose(&img).unwrap_or_else(|e| panic!("{e}"));
    let n = ClassicalNormals::default()
        .scene_normals(&img, &intr.shading)
        .unwrap_or_else(|e| panic!("{e}"));
    let valid = valid_pixels(&img, None);
    c.bench_function("light fit 512x384", |b| {
        b.iter(|| fit_light(black_box(&intr.shading), &n, &valid))
    });
}

fn end_to_end(c: &mut Criterion) {
    let shared =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/examples/composites/cone_chair");
    let limits = relight::decode::Limits::default();
    let (bg, comp, mask, label) = if shared.is_dir() {
        let load = |f: &str| {
            relight::decode::load_raster(&shared.join(f), limits).unwrap_or_else(|e| panic!("{e}"))
        };
        let mask = relight::decode::load_mask(&shared.join("mask.png"), limits)
            .unwrap_or_else(|e| panic!("{e}"));
        (
            load("bg.jpeg"),
            load("composite.png"),
            mask,
            "harmonize cone_chair 1333x2000",
        )
    } else {
        eprintln!("../shared/examples absent: end-to-end bench on a generated 2000x1333 composite");
        let (img, mask) = scene(2000, 1333);
        let r = Raster::from_linear_u8(&img, Transfer::Srgb);
        (r.clone(), r, mask, "harmonize generated 2000x1333")
    };
    let stages = Stages::default();
    let opts = Options::default();
    let mut g = c.benchmark_group("end to end");
    g.sample_size(10);
    g.bench_function(label, |b| {
        b.iter(|| {
            harmonize(
                &stages,
                &bg,
                &comp,
                &mask,
                LightOverride::default(),
                AlbedoMode::default(),
                &opts,
            )
        })
    });
    g.finish();
}

/// The shadow for one light (what every light-drag frame recomputes): the
/// ray-max pass over the object's mask and the receivers over the shadow's
/// region, on a 1224x816 composite, at 1:1 (the editor) and on the CLI's grid.
fn shadow_cast(c: &mut Criterion) {
    use relight::shadow::{cast, Caster, Ground, LightColors, ShadowSettings};
    let (w, h) = (1224, 816);
    let (_, mask) = scene(w, h);
    let rect = Rect {
        x: 0,
        y: 0,
        width: w,
        height: h,
    };
    let caster = Caster::new(&mask, rect).unwrap_or_else(|| panic!("mask selects nothing"));
    let ground = Ground::assumed();
    let light = Light::new(Vec3::new(-0.7, 0.5, 0.5), 1.0, 0.3);
    let mut g = c.benchmark_group("shadow");
    g.sample_size(20);
    for (name, grid) in [("1:1", usize::MAX), ("1024 grid", 1024)] {
        g.bench_function(format!("cast on 1224x816 ({name})"), |b| {
            b.iter(|| {
                black_box(cast(
                    &caster,
                    &ground,
                    &light,
                    LightColors::default(),
                    ShadowSettings::default(),
                    (w, h),
                    grid,
                ))
            })
        });
    }
    g.finish();
}

/// The editor's fast path per drag frame (`gui::render::preview`: Lambertian
/// shading, recombination, display encoding of three panes) on a 1 MP crop,
/// without the texture upload and rendering that `relight gui --bench-drag`
/// adds.
#[cfg(feature = "gui")]
fn editor_preview(c: &mut Criterion) {
    use relight::gui::edit::LightEdit;
    use relight::gui::render::{preview, SrgbLut};
    let object = relight::pipeline::analyse_object(&Stages::default(), crop_1mp(), no_progress)
        .unwrap_or_else(|e| panic!("{e}"));
    let light = LightEdit::from_light(&Light::new(Vec3::new(0.4, 0.5, 0.77), 1.0, 0.3));
    let lut = SrgbLut::default();
    let albedo = object.intrinsic.albedo.clone();
    let mut g = c.benchmark_group("editor");
    g.sample_size(20);
    g.bench_function("drag preview 1224x816 (1 MP crop)", |b| {
        b.iter(|| black_box(preview(&object, &light, &albedo, None, 1.0, &lut)))
    });
    // A CPU drag frame as the editor makes it (`--bench-drag`'s "object
    // filling the frame"): the 1 MP crop at the panes' scale 0.47 over the
    // display background, with the object's shadow cast on the drag's grid
    // (128 cells) across the frame; the 2x2 grid's two images, and all four.
    use eframe::egui::{Color32, ColorImage};
    use relight::gui::render::{preview_scaled, PreviewInputs, PreviewLayers, RegionBase};
    use relight::shadow::{cast, Caster, Ground, LightColors, ShadowSettings};
    let r = object.rect;
    let (w, h) = (r.x + r.width, r.y + r.height);
    let base_c = ColorImage::new([w, h], vec![Color32::from_gray(120); w * h]);
    let base_s = ColorImage::new([w, h], vec![Color32::from_gray(90); w * h]);
    let base = RegionBase {
        composite: &base_c,
        shading: &base_s,
    };
    let caster = Caster::new(&object.mask, r).unwrap_or_else(|| panic!("mask selects nothing"));
    let shadow = cast(
        &caster,
        &Ground::assumed(),
        &light.light(),
        LightColors::default(),
        ShadowSettings::default(),
        (w, h),
        128,
    );
    // As in the editor with the learned layers: RGB shading (a tint), a
    // coloured light and a refined shading from the re-shader.
    let mut object = object.clone();
    object.intrinsic.tint = Some(Rgb::filled(r.width, r.height, [1.05, 1.0, 0.9]));
    let light = LightEdit {
        color: [1.1, 0.98, 0.85],
        ambient_color: [0.9, 1.0, 1.1],
        ..light
    };
    let refined = object.intrinsic.shading.clone();
    let inputs = PreviewInputs {
        object: &object,
        light: &light,
        harmonized: &albedo,
        refined: Some(&refined),
        shading_gain: 1.0,
    };
    let grid = PreviewLayers {
        composite: true,
        shading: true,
        lambertian: false,
        shadow: false,
    };
    for (name, want) in [
        ("composite + shading", grid),
        ("all four", PreviewLayers::ALL),
    ] {
        g.bench_function(
            format!("drag frame at scale 0.47, 1 MP crop, shadow ({name})"),
            |b| {
                b.iter(|| {
                    black_box(preview_scaled(
                        r,
                        0.47,
                        &inputs,
                        &base,
                        shadow.as_ref(),
                        &lut,
                        want,
                    ))
                })
            },
        );
    }
    g.finish();
}

/// The editor's quick first pass: an object analysed at the working size
/// (256 px) resized back to its 1 MP display crop
/// ([`relight::pipeline::ObjectAnalysis::upsampled`]), the "resize to the
/// crop" stage of `--bench-open`'s job table.
fn upsample_analysis(c: &mut Criterion) {
    let crop = crop_1mp();
    let quick =
        relight::pipeline::analyse_object(&Stages::default(), crop.shrunk(256), no_progress)
            .unwrap_or_else(|e| panic!("{e}"));
    let mut g = c.benchmark_group("editor");
    g.sample_size(20);
    g.bench_function("working-size analysis resized to a 1 MP crop", |b| {
        b.iter(|| black_box(quick.clone().upsampled(crop.clone())))
    });
    g.finish();
}

#[cfg(feature = "gui")]
criterion_group!(
    benches,
    stages_at_1mp,
    light_fit,
    end_to_end,
    shadow_cast,
    editor_preview,
    upsample_analysis
);
#[cfg(not(feature = "gui"))]
criterion_group!(
    benches,
    stages_at_1mp,
    light_fit,
    end_to_end,
    shadow_cast,
    upsample_analysis
);
criterion_main!(benches);
