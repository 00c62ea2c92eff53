//! Runs `relight harmonize` on every folder of the shared real composites
//! (`../shared/examples/composites`, the paper's inference layout) and checks
//! the output invariants. Says so loudly when the folder is absent; under CI
//! (`CI=true`) its absence is a failure.

use std::path::{Path, PathBuf};
use std::process::Command;

fn examples() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/examples/composites");
    if dir.is_dir() {
        Some(dir)
    } else {
        let msg = format!("real-photo test NOT RUN: {} is absent", dir.display());
        assert!(
            std::env::var("CI").map_or(true, |v| v != "true"),
            "{msg} (required under CI)"
        );
        eprintln!("{msg}");
        None
    }
}

#[test]
fn harmonize_every_shared_composite() {
    let Some(dir) = examples() else { return };
    let mut folders: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    folders.sort();
    assert!(!folders.is_empty(), "no composites in {}", dir.display());
    let out = tempfile::tempdir().unwrap();
    for folder in folders {
        let name = folder.file_name().unwrap().to_string_lossy().into_owned();
        let find = |stem: &str| {
            relight::decode::find_image(&folder, stem)
                .unwrap_or_else(|| panic!("{stem}.* in {}", folder.display()))
        };
        let (bg, comp, mask) = (find("bg"), find("composite"), find("mask"));
        let out_png = out.path().join(format!("{name}.png"));
        let light = out.path().join(format!("{name}.json"));
        let status = Command::new(env!("CARGO_BIN_EXE_relight"))
            .args(["harmonize", "--bg"])
            .arg(&bg)
            .arg("--composite")
            .arg(&comp)
            .arg("--mask")
            .arg(&mask)
            .arg("--out")
            .arg(&out_png)
            .arg("--light-json")
            .arg(&light)
            .arg("--layers")
            .arg(out.path().join(&name))
            .status()
            .unwrap();
        assert!(status.success(), "{name}: relight failed");

        let input = image::open(&comp).unwrap();
        let output = image::open(&out_png).unwrap();
        assert_eq!(
            (input.width(), input.height()),
            (output.width(), output.height()),
            "{name}: size"
        );
        assert_eq!(input.color(), output.color(), "{name}: pixel format");
        let m = relight::decode::load_mask(&mask, relight::decode::Limits::default()).unwrap();
        let (a, b) = (input.to_rgb8(), output.to_rgb8());
        let mut changed = 0usize;
        let mut inside = 0usize;
        // DESIGN §4: outside the mask and outside the shadow's matte, byte-identical.
        let matte = image::open(out.path().join(&name).join("shadow.png"))
            .unwrap()
            .to_luma16();
        assert_eq!(
            matte.dimensions(),
            (input.width(), input.height()),
            "{name}: matte size"
        );
        for (i, (p, q)) in a.pixels().zip(b.pixels()).enumerate() {
            if m.data[i] <= 0.0 && matte.as_raw()[i] == 0 {
                assert_eq!(
                    p, q,
                    "{name}: pixel {i} outside the mask and the shadow changed"
                );
            } else {
                inside += 1;
                changed += usize::from(p != q);
            }
        }
        assert!(
            changed * 2 > inside,
            "{name}: only {changed} of {inside} object pixels changed"
        );

        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&light).unwrap()).unwrap();
        let d: Vec<f64> = json["direction"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let norm = d.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(
            (norm - 1.0).abs() < 1e-4,
            "{name}: direction {d:?} not unit"
        );
        assert!(d[2] >= 0.0, "{name}: light behind the scene");
        let (s, c) = (
            json["strength"].as_f64().unwrap(),
            json["ambient"].as_f64().unwrap(),
        );
        assert!(
            s.is_finite() && s >= 0.0 && c.is_finite() && c >= 0.0,
            "{name}: strength {s} ambient {c}"
        );
        eprintln!("{name}: light {d:?} strength {s:.3} ambient {c:.3}, {changed}/{inside} object pixels changed");
    }
}
