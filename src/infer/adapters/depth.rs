//! The `depth` slot: relative depth from RGB (Depth Anything V2 / MiDaS style).
//!
//! Input `[1, 3, H, W]` RGB in \[0,1\] (`input`, `normalize`; Depth Anything
//! V2 wants `normalize = "imagenet"` and `multiple = 14`), or `[1, 4, H, W]`:
//! the same plus the object's soft mask (all zeros for a whole scene), as the
//! built-in network (`assets/models/depth.onnx`, trained in `training/`)
//! expects. Output
//! `[1, 1, H, W]` or `[1, H, W]`: relative disparity, larger = closer
//! (`output = "disparity"`, the default, as MiDaS and Depth Anything V2
//! output), or depth, larger = farther (`output = "depth"`, inverted as
//! `1 / d`). The result is normalised to \[0,1\] per image (DESIGN §1): 1 is
//! the nearest pixel, 0 the farthest, 0.5 everywhere when flat.
//!
//! With `normals_from_depth = true` and no normals model, the normals slot
//! uses [`DepthNormals`]: normals of the height field
//! `depth * relief * long side` ([`crate::normals::height_to_normals`]).
//! Disparity is not metric, so these normals are a rough shape cue.

use std::sync::Arc;

use super::{encode_rgb, Runner};
use crate::buffer::{Image, Normals, Plane, Rgb};
use crate::depth::DepthEstimator;
use crate::error::Result;
use crate::infer::config::{DepthOutput, InputEncoding, Normalization, SlotConfig};
use crate::normals::{height_to_normals, NormalsEstimator};
use crate::resample::resize_plane;

/// Default depth range, as a fraction of the long side, for [`DepthNormals`].
pub const DEFAULT_RELIEF: f32 = 0.5;

/// Rescales `p` to \[0,1\] (min to 0, max to 1); a flat plane becomes 0.5.
#[must_use]
pub fn normalise_unit(p: &Plane) -> Plane {
    let (lo, hi) = p.min_max();
    let range = hi - lo;
    if range.is_nan() || range <= 1e-12 {
        return p.map(|_| 0.5);
    }
    let k = 1.0 / (hi - lo);
    p.map(|v| ((v - lo) * k).clamp(0.0, 1.0))
}

/// A depth network in the `depth` slot.
#[derive(Clone, Debug)]
pub struct OnnxDepth {
    runner: Runner,
    encoding: InputEncoding,
    normalize: Normalization,
    output: DepthOutput,
    /// 3 (RGB) or 4 (RGB + mask).
    channels: usize,
    name: String,
}

impl OnnxDepth {
    /// Wraps a runner bound to the `depth` slot, with the slot's options.
    #[must_use]
    pub fn new(runner: Runner, cfg: &SlotConfig) -> Self {
        let name = format!("onnx {}", runner.model.source().display());
        let channels = crate::infer::slots::input_channels(runner.slot, &runner.model);
        Self {
            channels,
            runner,
            encoding: cfg.input.unwrap_or_default(),
            normalize: cfg.normalize.unwrap_or_default(),
            output: cfg.output.unwrap_or_default(),
            name,
        }
    }

    /// Relative depth of `image` in \[0,1\], larger = closer, at its size.
    /// `mask` (same size) is the object's, `None` for a whole scene; only a
    /// four-channel model sees it.
    pub fn predict(&self, image: &Rgb, mask: Option<&Plane>) -> Result<Plane> {
        let mut t = encode_rgb(image, self.encoding, self.normalize);
        if self.channels == 4 {
            super::append_mask(&mut t, image, mask)?;
        }
        let out = self.runner.run_working(&t)?;
        let raw = out.plane(0);
        let disparity = match self.output {
            DepthOutput::Disparity => raw,
            DepthOutput::Depth => raw.map(|d| 1.0 / d.max(1e-6)),
        };
        let unit = normalise_unit(&disparity);
        Ok(resize_plane(&unit, image.width, image.height).map(|v| v.clamp(0.0, 1.0)))
    }
}

impl DepthEstimator for OnnxDepth {
    fn name(&self) -> &str {
        &self.name
    }

    fn depth(&self, image: &Rgb, _normals: &Normals, mask: &Plane) -> Result<Plane> {
        // An all-zero mask is a whole scene, as the network learned it.
        self.predict(image, Some(mask))
    }
}

/// Normals derived from a depth model (`normals_from_depth`).
#[derive(Clone, Debug)]
pub struct DepthNormals {
    depth: Arc<OnnxDepth>,
    relief: f32,
    name: String,
}

impl DepthNormals {
    /// Normals from `depth`, its \[0,1\] range spanning `relief` of the long side.
    #[must_use]
    pub fn new(depth: Arc<OnnxDepth>, relief: f32) -> Self {
        let name = format!("normals from depth ({})", depth.name);
        Self {
            depth,
            relief,
            name,
        }
    }

    fn normals(&self, image: &Rgb) -> Result<Normals> {
        let d = self.depth.predict(image, None)?;
        let scale = self.relief * image.width.max(image.height) as f32;
        let h: Plane = Image {
            width: d.width,
            height: d.height,
            data: d.data.iter().map(|v| v * scale).collect(),
        };
        Ok(height_to_normals(&h))
    }
}

impl NormalsEstimator for DepthNormals {
    fn name(&self) -> &str {
        &self.name
    }

    fn scene_normals(&self, image: &Rgb, _shading: &Plane) -> Result<Normals> {
        self.normals(image)
    }

    fn object_normals(&self, image: &Rgb, _shading: &Plane, _mask: &Plane) -> Result<Normals> {
        self.normals(image)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_normalisation() {
        let p = Plane::from_vec(3, 1, vec![2.0, 4.0, 3.0]).unwrap();
        assert_eq!(normalise_unit(&p).data, vec![0.0, 1.0, 0.5]);
        assert_eq!(normalise_unit(&Plane::filled(2, 2, 7.0)).data, vec![0.5; 4]);
    }
}
