//! Adapters between the pipeline's buffers (DESIGN §1 conventions) and
//! each slot's tensors: encoding inputs, running the model at its working
//! size (padded, optionally tiled), decoding outputs, and bringing them
//! back to the pipeline's resolution. One module per slot.

pub mod albedo;
pub mod depth;
pub mod intrinsic;
pub mod light;
pub mod normals;
pub mod reshade;

use std::path::Path;
use std::sync::Arc;

use super::config::{InputEncoding, Normalization, SlotConfig};
use super::session::Model;
use super::slots::{self, Slot};
use super::tiling::{round_up, run_tiled, Planar};
use crate::buffer::Rgb;
use crate::color::Transfer;
use crate::error::{Error, Result};
use crate::resample::fit_within;

/// ImageNet channel means (RGB), for [`Normalization::Imagenet`].
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// ImageNet channel standard deviations (RGB).
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// A model bound to its slot and run settings: what every adapter holds.
#[derive(Clone, Debug)]
pub struct Runner {
    /// The loaded, contract-checked model.
    pub model: Arc<Model>,
    /// The slot it serves.
    pub slot: Slot,
    /// Working long side (pixels).
    pub size: usize,
    /// H and W are padded to a multiple of this.
    pub multiple: usize,
    /// Tile side (0: whole image).
    pub tile: usize,
    /// Tile overlap.
    pub overlap: usize,
}

impl Runner {
    /// Loads `path` and checks it against `slot`'s contract.
    pub fn load(slot: Slot, path: &Path, cfg: &SlotConfig) -> Result<Self> {
        let model = Model::load(path)?;
        Self::new(slot, Arc::new(model), cfg)
    }

    /// Binds an already loaded model after checking its contract.
    pub fn new(slot: Slot, model: Arc<Model>, cfg: &SlotConfig) -> Result<Self> {
        slots::validate(slot, &model)?;
        Ok(Self {
            model,
            slot,
            size: cfg.size_or(slot),
            multiple: cfg.multiple_or(slot),
            tile: cfg.tile_or_zero(),
            overlap: cfg.overlap_or(),
        })
    }

    fn error(&self, reason: String) -> Error {
        Error::Model {
            path: self.model.source().to_owned(),
            reason,
        }
    }

    /// One forward pass of a `[C, H, W]` tensor of any size: padded to the
    /// multiple (or resized to the model's fixed size), run, and the result
    /// cropped (or resized) back to `H x W`. The output must be
    /// `[1, C', h, w]` or `[1, h, w]`, with finite values.
    pub fn forward(&self, input: &Planar) -> Result<Planar> {
        let (w, h) = (input.width, input.height);
        let (tensor, pw, ph) = match slots::fixed_size(&self.model) {
            Some((fh, fw)) => (input.resize(fw, fh), fw, fh),
            None => {
                let (pw, ph) = (round_up(w, self.multiple), round_up(h, self.multiple));
                (input.pad_edges(pw, ph), pw, ph)
            }
        };
        let (shape, data) = self
            .model
            .run(&tensor.data, &[1, tensor.channels, ph, pw])?;
        let (c, oh, ow) = match shape.as_slice() {
            [1, c, oh, ow] => (*c, *oh, *ow),
            [1, oh, ow] => (1, *oh, *ow),
            other => {
                return Err(self.error(format!(
                    "returned an output of shape {other:?} for input [1, {}, {ph}, {pw}]; the {} contract expects [1, C, H, W]",
                    tensor.channels, self.slot
                )))
            }
        };
        if !data.iter().all(|v| v.is_finite()) {
            let bad = data.iter().filter(|v| !v.is_finite()).count();
            return Err(self.error(format!(
                "produced {bad} NaN or infinite values of {}",
                data.len()
            )));
        }
        let out = Planar::new(c, oh, ow, data)
            .ok_or_else(|| self.error("output shape does not match its data".into()))?;
        if oh == 0 || ow == 0 {
            return Err(self.error("returned an empty output".into()));
        }
        if slots::fixed_size(&self.model).is_some() || (oh, ow) != (ph, pw) {
            // A different output resolution: the valid region scales with it.
            let cw = (w * ow).div_ceil(pw).clamp(1, ow);
            let ch = (h * oh).div_ceil(ph).clamp(1, oh);
            let region = if slots::fixed_size(&self.model).is_some() {
                out
            } else {
                out.crop(0, 0, cw, ch)
            };
            Ok(region.resize(w, h))
        } else {
            Ok(out.crop(0, 0, w, h))
        }
    }

    /// Runs on `input` at the working size: shrunk so its long side is at
    /// most [`size`](Self::size), then whole or in tiles. The result is at
    /// the working size (`Planar` of the shrunk size); callers bring it back.
    pub fn run_working(&self, input: &Planar) -> Result<Planar> {
        let (ww, wh) = fit_within(input.width, input.height, self.size);
        let small = input.resize(ww, wh);
        run_tiled(&small, self.tile, self.overlap, |t| self.forward(t))
    }

    /// The working size for an image of `width x height`.
    #[must_use]
    pub fn working_size(&self, width: usize, height: usize) -> (usize, usize) {
        fit_within(width, height, self.size)
    }
}

/// Linear RGB as a `[3, H, W]` tensor in the given encoding and normalisation.
#[must_use]
pub fn encode_rgb(image: &Rgb, encoding: InputEncoding, norm: Normalization) -> Planar {
    let n = image.width * image.height;
    let mut data = vec![0.0f32; 3 * n];
    for (i, p) in image.data.iter().enumerate() {
        for c in 0..3 {
            let v = p[c].clamp(0.0, 1.0);
            let v = match encoding {
                InputEncoding::Srgb => Transfer::Srgb.from_linear(v),
                InputEncoding::Linear => v,
            };
            data[c * n + i] = match norm {
                Normalization::None => v,
                Normalization::Imagenet => (v - IMAGENET_MEAN[c]) / IMAGENET_STD[c],
            };
        }
    }
    Planar {
        channels: 3,
        height: image.height,
        width: image.width,
        data,
    }
}

/// Appends the object's soft `mask` (clamped to \[0,1\]) to `t` as a fourth
/// channel, or zeros for a whole scene (`None`): the input of the built-in
/// normals and depth networks. The mask must be the image's size.
pub fn append_mask(t: &mut Planar, image: &Rgb, mask: Option<&crate::buffer::Plane>) -> Result<()> {
    let n = image.width * image.height;
    match mask {
        Some(m) if (m.width, m.height) != (image.width, image.height) => {
            return Err(Error::Invalid(format!(
                "object mask is {}x{} but its image is {}x{}",
                m.width, m.height, image.width, image.height
            )));
        }
        Some(m) => t.data.extend(m.data.iter().map(|v| {
            if v.is_finite() {
                v.clamp(0.0, 1.0)
            } else {
                0.0
            }
        })),
        None => t.data.resize(4 * n, 0.0),
    }
    t.channels = 4;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mask_becomes_the_fourth_channel() {
        let img = Rgb::filled(2, 1, [0.5; 3]);
        let mut t = encode_rgb(&img, InputEncoding::Linear, Normalization::None);
        let mask = crate::buffer::Plane {
            width: 2,
            height: 1,
            data: vec![f32::NAN, 2.0],
        };
        append_mask(&mut t, &img, Some(&mask)).unwrap();
        assert_eq!((t.channels, t.channel(3)), (4, &[0.0, 1.0][..]));
        let mut scene = encode_rgb(&img, InputEncoding::Linear, Normalization::None);
        append_mask(&mut scene, &img, None).unwrap();
        assert_eq!(scene.channel(3), &[0.0, 0.0]);
        let wrong = crate::buffer::Plane::filled(3, 1, 1.0);
        let mut t = encode_rgb(&img, InputEncoding::Linear, Normalization::None);
        assert!(append_mask(&mut t, &img, Some(&wrong)).is_err());
    }

    #[test]
    fn rgb_encodings() {
        let img = Rgb::filled(2, 1, [0.0, 0.214_041, 1.0]);
        let lin = encode_rgb(&img, InputEncoding::Linear, Normalization::None);
        assert_eq!(lin.channel(2), &[1.0, 1.0]);
        let srgb = encode_rgb(&img, InputEncoding::Srgb, Normalization::None);
        assert!((srgb.channel(1)[0] - 0.5).abs() < 1e-3);
        let inet = encode_rgb(&img, InputEncoding::Linear, Normalization::Imagenet);
        assert!((inet.channel(0)[0] + 0.485 / 0.229).abs() < 1e-5);
    }
}
