//! Wall-clock timing of the editor's whole first analysis (`relight models
//! --bench`): the background analysed at its working size
//! ([`Options::light_size`]) and the object crop at the editor's working
//! size, with the configured stages, step by step. The input is generated
//! (a smooth textured 2000x1333 scene with an elliptical object), since the
//! networks' cost depends on the input's size, not its content.

use std::time::{Duration, Instant};

use crate::buffer::{Plane, Rgb};
use crate::color::Transfer;
use crate::error::Result;
use crate::raster::Raster;

use super::{
    analyse_object, analyse_scene, object_crop, scene_image, AnalysisStep, Options, Stages,
};

/// One step's median wall time.
#[derive(Clone, Debug, PartialEq)]
pub struct StepTime {
    /// `"scene"` or `"object"`.
    pub part: &'static str,
    pub step: AnalysisStep,
    /// The step's input (width, height).
    pub size: (usize, usize),
    pub median_ms: f64,
}

/// The first analysis's steps and the median of its total wall time.
#[derive(Clone, Debug, PartialEq)]
pub struct AnalysisTiming {
    /// The background's full size.
    pub background: (usize, usize),
    pub steps: Vec<StepTime>,
    /// Median over the passes of the whole analysis (not the sum of the
    /// steps' medians).
    pub total_ms: f64,
    /// The warm-up pass's total: the sessions' first run at these sizes,
    /// what an editor's very first analysis pays.
    pub first_pass_ms: f64,
}

/// A deterministic `width x height` sRGB test scene and a centred
/// elliptical object mask covering about a fifth of it.
#[must_use]
pub fn test_scene(width: usize, height: usize) -> (Raster, Plane) {
    let mut img = Rgb::filled(width, height, [0.0; 3]);
    let mut mask = Plane::filled(width, height, 0.0);
    for y in 0..height {
        for x in 0..width {
            let (u, v) = (x as f32 / width as f32, y as f32 / height as f32);
            let check = if (x / 53 + y / 41) % 2 == 0 {
                0.8
            } else {
                0.45
            };
            let shade = 0.25 + 0.7 * (1.0 - u) * (0.5 + 0.5 * (v * 5.0).sin().abs());
            img.set(x, y, [check * shade, 0.75 * check * shade, 0.55 * shade]);
            let (dx, dy) = ((u - 0.5) / 0.22, (v - 0.55) / 0.3);
            if dx * dx + dy * dy < 1.0 {
                mask.set(x, y, 1.0);
            }
        }
    }
    (Raster::from_linear_u8(&img, Transfer::Srgb), mask)
}

/// Times the first analysis of a `background` (width, height) scene the way
/// the editor runs it: [`scene_image`] at `opts.light_size` then
/// [`analyse_scene`]; the object's crop ([`object_crop`] at display
/// resolution) shrunk to `object_side` on its long side, then
/// [`analyse_object`]. One warm-up pass (sessions plan their first size),
/// then the median of `repeats` passes. Image preparation (resizing,
/// cropping) is outside the times: they are the stages' own.
pub fn time_first_analysis(
    stages: &Stages,
    opts: &Options,
    background: (usize, usize),
    object_side: usize,
    repeats: usize,
) -> Result<AnalysisTiming> {
    let (raster, mask) = test_scene(background.0, background.1);
    let full_opts = Options {
        max_size: usize::MAX,
        ..*opts
    };
    let scene_in = scene_image(&raster, opts);
    let crop = object_crop(&raster, &mask, &full_opts)?.shrunk(object_side);
    let sizes = [
        ("scene", (scene_in.width, scene_in.height)),
        ("object", (crop.image.width, crop.image.height)),
    ];
    /// One pass: each step's (part, step, time) in order, and its total.
    struct Pass {
        steps: Vec<(&'static str, AnalysisStep, Duration)>,
        total: Duration,
    }
    let mut passes: Vec<Pass> = Vec::new();
    for _ in 0..=repeats.max(1) {
        let mut marks: Vec<(&'static str, AnalysisStep, Instant)> = Vec::new();
        let start = Instant::now();
        analyse_scene(stages, scene_in.clone(), None, |s| -> Result<()> {
            marks.push(("scene", s, Instant::now()));
            Ok(())
        })?;
        let between = Instant::now();
        analyse_object(stages, crop.clone(), |s| -> Result<()> {
            marks.push(("object", s, Instant::now()));
            Ok(())
        })?;
        let end = Instant::now();
        // Each step lasts until the next mark, or its part's end; the copy
        // of the object's crop between the parts is left out.
        let steps = marks
            .iter()
            .enumerate()
            .map(|(i, &(part, step, t))| {
                let next = match marks.get(i + 1) {
                    Some(&(p, _, n)) if p == part => n,
                    _ if part == "scene" => between,
                    _ => end,
                };
                (part, step, next - t)
            })
            .collect();
        passes.push(Pass {
            steps,
            total: end - start,
        });
    }
    let first = passes.remove(0).total;
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    let steps = passes[0]
        .steps
        .iter()
        .enumerate()
        .map(|(i, &(part, step, _))| StepTime {
            part,
            step,
            size: sizes.iter().find(|s| s.0 == part).map_or((0, 0), |s| s.1),
            median_ms: median(passes.iter().map(|p| ms(p.steps[i].2)).collect()),
        })
        .collect();
    Ok(AnalysisTiming {
        background,
        steps,
        total_ms: median(passes.iter().map(|p| ms(p.total)).collect()),
        first_pass_ms: ms(first),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_every_step_of_both_parts_at_their_working_sizes() {
        let opts = Options {
            light_size: 64,
            ..Options::default()
        };
        let t = time_first_analysis(&Stages::default(), &opts, (120, 80), 32, 1).unwrap();
        let got: Vec<_> = t.steps.iter().map(|s| (s.part, s.step)).collect();
        use AnalysisStep::*;
        assert_eq!(
            got,
            [
                ("scene", Decomposition),
                ("scene", Normals),
                ("scene", Light),
                ("object", Decomposition),
                ("object", Normals),
                ("object", Depth),
            ]
        );
        assert_eq!(t.steps[0].size, (64, 43));
        assert!(t.steps[3].size.0.max(t.steps[3].size.1) <= 32);
        let sum: f64 = t.steps.iter().map(|s| s.median_ms).sum();
        assert!(t.total_ms >= 0.0 && t.first_pass_ms >= 0.0 && sum >= 0.0);
    }
}
