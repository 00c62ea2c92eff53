//! The `normals` slot: a network that maps RGB to camera-space normals.
//!
//! Input `[1, 3, H, W]` RGB in \[0,1\] (`input = "srgb"` by default, or
//! `"linear"`; optional ImageNet `normalize`), or `[1, 4, H, W]`: the same
//! plus the object's soft mask. Output `[1, 3, H, W]` normals
//! in the configured axes and range, converted to relight's camera space
//! (x right, y up, z toward the viewer) and renormalised:
//!
//! - `convention = "relight"` (alias `opengl`): used as is;
//! - `convention = "opencv"` (x right, y down, z away from the viewer; the
//!   camera axes of MoGe / MoGe-2 and Metric3D v2): `(x, y, z) -> (x, -y, -z)`,
//!   so a wall facing the camera, `(0, 0, -1)` in OpenCV axes, becomes `(0, 0, 1)`;
//! - `range = "signed"` for components in [-1, 1], `"unit"` for `(n + 1) / 2`.
//!
//! Scene and object normals both come from one forward pass on the image
//! given (the whole background, or the object's crop with its
//! surroundings). A model with a fourth input channel also gets the
//! object's soft mask there (all zeros for a whole scene), as the built-in
//! network (`assets/models/normals.onnx`, trained in `training/`) expects.

use glam::Vec3;

use super::{encode_rgb, Runner};
use crate::buffer::{Image, Normals, Plane, Rgb};
use crate::error::Result;
use crate::infer::config::{
    InputEncoding, Normalization, NormalsConvention, NormalsRange, SlotConfig,
};
use crate::infer::tiling::Planar;
use crate::normals::NormalsEstimator;
pub use crate::resample::resize_normals;

/// One model output value converted to a relight unit normal.
#[must_use]
pub fn decode_normal(v: [f32; 3], convention: NormalsConvention, range: NormalsRange) -> Vec3 {
    let mut n = Vec3::from_array(v);
    if range == NormalsRange::Unit {
        n = n * 2.0 - Vec3::ONE;
    }
    if convention == NormalsConvention::Opencv {
        n = Vec3::new(n.x, -n.y, -n.z);
    }
    n.normalize_or(Vec3::Z)
}

/// Averages `out` with `back`, the answer for the mirrored input flipped
/// back: channel 0 (x, right in both conventions) points the other way in
/// the mirror image, so it is negated (`1 - v` in the unit range).
fn average_mirrored(out: &mut Planar, back: &Planar, range: NormalsRange) {
    let n = out.width * out.height;
    let (x, rest) = out.data.split_at_mut(n);
    let (bx, brest) = back.data.split_at(n);
    for (o, b) in x.iter_mut().zip(bx) {
        let b = match range {
            NormalsRange::Signed => -b,
            NormalsRange::Unit => 1.0 - b,
        };
        *o = 0.5 * (*o + b);
    }
    for (o, b) in rest.iter_mut().zip(brest) {
        *o = 0.5 * (*o + b);
    }
}

/// A normals network in the `normals` slot.
#[derive(Clone, Debug)]
pub struct OnnxNormals {
    runner: Runner,
    encoding: InputEncoding,
    normalize: Normalization,
    convention: NormalsConvention,
    range: NormalsRange,
    /// 3 (RGB) or 4 (RGB + mask).
    channels: usize,
    /// Also run the mirrored image and average the two answers (x negated
    /// on the mirrored one): [`OnnxNormals::with_mirror_average`].
    mirror_average: bool,
    name: String,
}

impl OnnxNormals {
    /// Wraps a runner bound to the `normals` slot, with the slot's options.
    #[must_use]
    pub fn new(runner: Runner, cfg: &SlotConfig) -> Self {
        let name = format!("onnx {}", runner.model.source().display());
        let channels = crate::infer::slots::input_channels(runner.slot, &runner.model);
        Self {
            channels,
            runner,
            encoding: cfg.input.unwrap_or_default(),
            normalize: cfg.normalize.unwrap_or_default(),
            convention: cfg.convention.unwrap_or_default(),
            range: cfg.range.unwrap_or_default(),
            mirror_average: false,
            name,
        }
    }

    /// Runs each object crop twice, as it is and mirrored left to right,
    /// and averages the two (the mirrored answer flipped back, its x
    /// negated): the network's left/right habits cancel, at twice the
    /// crop's forward time. Whole scenes run once (a background is many
    /// times the crop's pixels). Measured with the shipped network on the
    /// 45 held-out scenes a split (`training/layers_eval.py`): object-normal
    /// median 20.05 -> 19.82 degrees on "select", 19.14 -> 18.67 on "test"
    /// (NORMALS_MODEL_CARD.md).
    #[must_use]
    pub fn with_mirror_average(mut self, on: bool) -> Self {
        self.mirror_average = on;
        self
    }

    /// Normals of `image`, at its size; `mask` (same size) is the object's,
    /// `None` for a whole scene. Only a four-channel model sees it.
    pub fn predict(&self, image: &Rgb, mask: Option<&Plane>) -> Result<Normals> {
        let mut t = encode_rgb(image, self.encoding, self.normalize);
        if self.channels == 4 {
            super::append_mask(&mut t, image, mask)?;
        }
        let mut out = self.runner.run_working(&t)?;
        if self.mirror_average && mask.is_some() {
            let back = self.runner.run_working(&t.mirrored())?.mirrored();
            average_mirrored(&mut out, &back, self.range);
        }
        let n = out.width * out.height;
        let (cx, cy, cz) = (
            out.channel(0),
            out.channel(1),
            out.channel(2.min(out.channels - 1)),
        );
        let data = (0..n)
            .map(|i| decode_normal([cx[i], cy[i], cz[i]], self.convention, self.range))
            .collect();
        let small = Image {
            width: out.width,
            height: out.height,
            data,
        };
        Ok(resize_normals(&small, image.width, image.height))
    }
}

impl NormalsEstimator for OnnxNormals {
    fn name(&self) -> &str {
        &self.name
    }

    fn scene_normals(&self, image: &Rgb, _shading: &Plane) -> Result<Normals> {
        self.predict(image, None)
    }

    fn object_normals(&self, image: &Rgb, _shading: &Plane, mask: &Plane) -> Result<Normals> {
        self.predict(image, Some(mask))
    }
}

/// The shipped default: a network's normals for the placed object, another
/// estimator's (the classical wall/floor layout prior) for the scene and so
/// for the light fit. Measured on the held-out renders
/// (`training/layers_eval.py`), the shipped network's scene normals are
/// closer to the truth than the layout prior's (9.2 vs 14.0 degrees median
/// on "select") but the light fitted on them is worse (104 vs 53 degrees):
/// once the normals have sideways components, the least-squares fit
/// explains cast shadows and the Retinex shading's texture leakage as light
/// direction. `--model normals=assets/models/normals.onnx` (the file) runs
/// the network for both.
pub struct ObjectNormals {
    object: std::sync::Arc<dyn NormalsEstimator>,
    scene: std::sync::Arc<dyn NormalsEstimator>,
    name: String,
}

impl ObjectNormals {
    /// `object` for the object crop, `scene` for the background, which the
    /// name calls `scene_label` (the classical estimator's own name is about
    /// its object part).
    #[must_use]
    pub fn new(
        object: std::sync::Arc<dyn NormalsEstimator>,
        scene: std::sync::Arc<dyn NormalsEstimator>,
        scene_label: &str,
    ) -> Self {
        let name = format!("{} (object), {scene_label} (scene)", object.name());
        Self {
            object,
            scene,
            name,
        }
    }
}

impl NormalsEstimator for ObjectNormals {
    fn name(&self) -> &str {
        &self.name
    }

    fn scene_normals(&self, image: &Rgb, shading: &Plane) -> Result<Normals> {
        self.scene.scene_normals(image, shading)
    }

    fn object_normals(&self, image: &Rgb, shading: &Plane, mask: &Plane) -> Result<Normals> {
        self.object.object_normals(image, shading, mask)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opencv_axes_map_to_relight() {
        let n = decode_normal(
            [0.0, 0.0, -1.0],
            NormalsConvention::Opencv,
            NormalsRange::Signed,
        );
        assert!((n - Vec3::Z).length() < 1e-6);
        let n = decode_normal(
            [0.48, 0.36, -0.8],
            NormalsConvention::Opencv,
            NormalsRange::Signed,
        );
        assert!((n - Vec3::new(0.48, -0.36, 0.8)).length() < 1e-6);
        // (n+1)/2 storage of +y (up) in relight axes.
        let n = decode_normal(
            [0.5, 1.0, 0.5],
            NormalsConvention::Relight,
            NormalsRange::Unit,
        );
        assert!((n - Vec3::Y).length() < 1e-6);
        // Degenerate output: facing the viewer.
        let n = decode_normal([0.0; 3], NormalsConvention::Relight, NormalsRange::Signed);
        assert_eq!(n, Vec3::Z);
    }
}
