//! The `reshade` slot: the paper's re-shading network I/O (section 4.2).
//!
//! Input: `[1, 9, H, W]` made by [`crate::reshade::encode_input`] (mask;
//! `A * S~` linear RGB; inverse Lambertian shading `1/(1+S~)`; normals
//! `(n+1)/2`; depth in \[0,1\]), or `[1, 10, H, W]` for a model that declares
//! ten inputs: the same plus [`crate::reshade::LIGHT_SET_CHANNEL`]. Output:
//! `[1, 1, H, W]` inverse shading `1/(1+S)`, decoded by
//! [`crate::reshade::decode_inverse_shading`]. H and W multiples of 32
//! (edge-replicated padding, cropped back).
//!
//! The network runs at a capped working size (long side
//! [`Runner::size`], 256 by default, see [`crate::infer::Slot::default_size`]): the object crop is shrunk, refined,
//! and the refinement is brought back as the ratio `refined / lambertian`,
//! upsampled and multiplied onto the full-resolution Lambertian shading, so
//! the Lambertian's detail survives and the network never sees more pixels
//! than its working size (or its tile, when tiling is configured).

use super::normals::resize_normals;
use super::Runner;
use crate::buffer::{Image, Plane};
use crate::error::Result;
use crate::resample::{resize_plane, resize_rgb};
use crate::reshade::{decode_inverse_shading, encode_input_channels, ReshadeInput, Reshader};

use super::super::tiling::{run_tiled, Planar};

/// Offset that keeps the ratio `(refined + EPS) / (lambertian + EPS)` finite in the dark.
const RATIO_EPS: f32 = 1e-3;

/// A re-shading network in the `reshade` slot.
#[derive(Clone, Debug)]
pub struct OnnxReshader {
    runner: Runner,
    name: String,
    /// Input channels the model takes (9, or 10 with `light_set`).
    channels: usize,
}

impl OnnxReshader {
    /// Wraps a runner bound to the `reshade` slot.
    #[must_use]
    pub fn new(runner: Runner) -> Self {
        let name = format!("onnx {}", runner.model.source().display());
        let channels = super::super::slots::input_channels(runner.slot, &runner.model);
        Self {
            runner,
            name,
            channels,
        }
    }

    /// Refined shading at the working size, from inputs already at that size.
    fn refine(&self, input: &ReshadeInput<'_>) -> Result<Plane> {
        let (w, h) = (input.mask.width, input.mask.height);
        let tensor = Planar {
            channels: self.channels,
            height: h,
            width: w,
            data: encode_input_channels(input, self.channels),
        };
        let out = run_tiled(&tensor, self.runner.tile, self.runner.overlap, |t| {
            self.runner.forward(t)
        })?;
        Ok(Image {
            width: w,
            height: h,
            data: out
                .channel(0)
                .iter()
                .map(|&x| decode_inverse_shading(x))
                .collect(),
        })
    }
}

impl Reshader for OnnxReshader {
    fn name(&self) -> &str {
        &self.name
    }

    fn reshade(&self, input: &ReshadeInput<'_>) -> Result<Plane> {
        let (w, h) = (input.mask.width, input.mask.height);
        let (ww, wh) = self.runner.working_size(w, h);
        if (ww, wh) == (w, h) {
            return self.refine(input);
        }
        let mask = resize_plane(input.mask, ww, wh).map(|a| a.clamp(0.0, 1.0));
        let rgb = resize_rgb(input.rgb, ww, wh);
        let lambertian = resize_plane(input.lambertian, ww, wh).map(|s| s.max(0.0));
        let normals = resize_normals(input.normals, ww, wh);
        let depth = resize_plane(input.depth, ww, wh);
        let small = ReshadeInput {
            mask: &mask,
            rgb: &rgb,
            lambertian: &lambertian,
            normals: &normals,
            depth: &depth,
            origin: input.origin,
        };
        let refined = self.refine(&small)?;
        let ratio = refined.zip_map(&lambertian, |r, l| (r + RATIO_EPS) / (l + RATIO_EPS));
        let ratio = resize_plane(&ratio, w, h);
        Ok(ratio.zip_map(input.lambertian, |k, l| {
            (k * (l.max(0.0) + RATIO_EPS) - RATIO_EPS).max(0.0)
        }))
    }
}
