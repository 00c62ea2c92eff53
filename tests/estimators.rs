#![allow(clippy::unwrap_used)]
//! Accuracy of the built-in estimators on synthetic ground truth
//! (`relight::synthetic::standard_set`), against trivial baselines.
//!
//! Run with `cargo test --test estimators -- --nocapture` to see the table.
//! The decomposition's speed at ~1 MP: `cargo test --release --lib
//! intrinsic::tests::timing -- --ignored --nocapture`.

use glam::Vec3;
use relight::buffer::{Normals, Plane, Rgb};
use relight::intrinsic::{IntrinsicEstimator, RetinexDecomposer};
use relight::normals::{ClassicalNormals, NormalsEstimator};
use relight::synthetic::{self, Scene};

/// Scale-invariant MSE: `min over alpha of mean (alpha est - gt)^2` over the
/// samples (one alpha for all of them).
fn si_mse(est: &[f32], gt: &[f32]) -> f64 {
    let (mut eg, mut ee) = (0.0f64, 0.0f64);
    for (&e, &g) in est.iter().zip(gt) {
        eg += f64::from(e) * f64::from(g);
        ee += f64::from(e) * f64::from(e);
    }
    let alpha = if ee > 0.0 { eg / ee } else { 0.0 };
    est.iter()
        .zip(gt)
        .map(|(&e, &g)| (alpha * f64::from(e) - f64::from(g)).powi(2))
        .sum::<f64>()
        / est.len().max(1) as f64
}

fn flat(rgb: &Rgb, valid: &[bool]) -> Vec<f32> {
    rgb.data
        .iter()
        .zip(valid)
        .filter(|(_, &v)| v)
        .flat_map(|(p, _)| *p)
        .collect()
}

fn flat_plane(p: &Plane, valid: &[bool]) -> Vec<f32> {
    p.data
        .iter()
        .zip(valid)
        .filter(|(_, &v)| v)
        .map(|(&x, _)| x)
        .collect()
}

/// Mean angle in degrees between `est` and `gt` where `sel` holds.
fn angle_error(est: &Normals, gt: &Normals, sel: impl Fn(usize) -> bool) -> f64 {
    let (mut s, mut n) = (0.0f64, 0usize);
    for i in 0..gt.len() {
        if sel(i) {
            let c = est.data[i]
                .normalize_or(Vec3::Z)
                .dot(gt.data[i])
                .clamp(-1.0, 1.0);
            s += f64::from(c.acos().to_degrees());
            n += 1;
        }
    }
    s / n.max(1) as f64
}

/// Direction of the pipeline's light fit (`relight::light::fit_light`, DESIGN
/// §1) of `shading` against `normals` over the valid pixels of `image`.
fn fit_light(image: &Rgb, normals: &Normals, shading: &Plane) -> Vec3 {
    let weight = relight::light::valid_pixels(image, None);
    relight::light::fit_light(shading, normals, &weight).map_or(Vec3::Z, |f| f.light.direction)
}

fn angle_deg(a: Vec3, b: Vec3) -> f64 {
    f64::from(
        a.normalize_or(Vec3::Z)
            .dot(b.normalize_or(Vec3::Z))
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees(),
    )
}

#[derive(Default, Clone, Copy)]
struct Row {
    albedo: (f64, f64),
    shading: (f64, f64),
    object: (f64, f64),
    scene: (f64, f64),
    light: (f64, f64),
}

fn evaluate(s: &Scene) -> Row {
    let retinex = RetinexDecomposer::default();
    let normals = ClassicalNormals::default();
    let d = retinex.decompose(&s.image).unwrap();
    let valid: Vec<bool> = s
        .image
        .data
        .iter()
        .map(|p| p.iter().sum::<f32>() > 1e-4)
        .collect();
    let gt_a = flat(&s.albedo, &valid);
    let gt_s = flat_plane(&s.shading, &valid);
    let grey = vec![0.5f32; gt_a.len()];
    let lum = flat_plane(&s.image.luminance(), &valid);

    let obj = normals
        .object_normals(&s.image, &d.shading, &s.mask)
        .unwrap();
    let scn = normals.scene_normals(&s.image, &d.shading).unwrap();
    let z = Normals::filled(s.image.width, s.image.height, Vec3::Z);
    let inside = |i: usize| s.mask.data[i] > 0.5;
    let outside = |i: usize| s.mask.data[i] <= 0.5;
    Row {
        albedo: (
            si_mse(&flat(&d.albedo, &valid), &gt_a),
            si_mse(&grey, &gt_a),
        ),
        shading: (
            si_mse(&flat_plane(&d.shading, &valid), &gt_s),
            si_mse(&lum, &gt_s),
        ),
        object: (
            angle_error(&obj, &s.normals, inside),
            angle_error(&z, &s.normals, inside),
        ),
        scene: (
            angle_error(&scn, &s.normals, outside),
            angle_error(&z, &s.normals, outside),
        ),
        light: (
            angle_deg(fit_light(&s.image, &scn, &d.shading), s.light),
            angle_deg(fit_light(&s.image, &z, &d.shading), s.light),
        ),
    }
}

#[test]
fn estimator_errors() {
    let set = synthetic::standard_set();
    let t0 = std::time::Instant::now();
    let rows: Vec<(String, Row)> = set
        .iter()
        .map(|s| (format!("{:?}", s.kind), evaluate(s)))
        .collect();
    eprintln!("\nestimator errors on synthetic::standard_set() (ours / trivial baseline)");
    eprintln!("baselines: albedo = constant grey, shading = luminance, normals = (0,0,1)");
    eprintln!(
        "{:<9} {:>19} {:>19} {:>15} {:>15} {:>15}",
        "scene", "albedo SI-MSE", "shading SI-MSE", "object deg", "scene deg", "light deg"
    );
    let mut mean = Row::default();
    let k = rows.len() as f64;
    for (name, r) in &rows {
        eprintln!(
            "{:<9} {:>9.5}/{:<9.5} {:>9.5}/{:<9.5} {:>7.2}/{:<7.2} {:>7.2}/{:<7.2} {:>7.2}/{:<7.2}",
            name,
            r.albedo.0,
            r.albedo.1,
            r.shading.0,
            r.shading.1,
            r.object.0,
            r.object.1,
            r.scene.0,
            r.scene.1,
            r.light.0,
            r.light.1
        );
        for (m, v) in [
            (&mut mean.albedo, r.albedo),
            (&mut mean.shading, r.shading),
            (&mut mean.object, r.object),
            (&mut mean.scene, r.scene),
            (&mut mean.light, r.light),
        ] {
            m.0 += v.0 / k;
            m.1 += v.1 / k;
        }
    }
    let r = mean;
    eprintln!(
        "{:<9} {:>9.5}/{:<9.5} {:>9.5}/{:<9.5} {:>7.2}/{:<7.2} {:>7.2}/{:<7.2} {:>7.2}/{:<7.2}",
        "MEAN",
        r.albedo.0,
        r.albedo.1,
        r.shading.0,
        r.shading.1,
        r.object.0,
        r.object.1,
        r.scene.0,
        r.scene.1,
        r.light.0,
        r.light.1
    );
    eprintln!("({} scenes in {:.2?})", rows.len(), t0.elapsed());
    assert!(
        r.albedo.0 < r.albedo.1,
        "albedo no better than constant grey"
    );
    assert!(
        r.shading.0 < r.shading.1,
        "shading no better than luminance"
    );
    assert!(
        r.object.0 < r.object.1,
        "object normals no better than (0,0,1)"
    );
    assert!(
        r.scene.0 < r.scene.1,
        "scene normals no better than (0,0,1)"
    );
    assert!(
        r.light.0 < r.light.1,
        "light fit no better than with (0,0,1) normals"
    );
}

/// The scenes above 256 px go through the coarse-grid path of the Retinex
/// (weighted solve on a smaller grid, guided upsampling of the correction):
/// it must still beat the luminance baseline clearly.
#[test]
fn retinex_at_higher_resolution() {
    let set = synthetic::standard_set_at(512, 384);
    let r = RetinexDecomposer::default();
    let (mut ours, mut base) = (0.0, 0.0);
    for s in &set {
        let d = r.decompose(&s.image).unwrap();
        let valid = vec![true; s.image.len()];
        let gt = flat_plane(&s.shading, &valid);
        ours += si_mse(&flat_plane(&d.shading, &valid), &gt) / set.len() as f64;
        base += si_mse(&flat_plane(&s.image.luminance(), &valid), &gt) / set.len() as f64;
    }
    eprintln!("512x384 shading SI-MSE: ours {ours:.5}, luminance {base:.5}");
    assert!(ours < 0.7 * base, "ours {ours} vs luminance {base}");
}
