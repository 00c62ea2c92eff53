//! Intrinsic decomposition `I = A * S` (albedo RGB in [0,1], grey shading >= 0).

use crate::buffer::{Plane, Rgb};
use crate::error::Result;

/// Albedo and shading of an image, with `albedo * shading == image` per pixel.
#[derive(Clone, Debug)]
pub struct Intrinsic {
    pub albedo: Rgb,
    pub shading: Plane,
}

/// A method that splits linear RGB into albedo and shading.
pub trait IntrinsicEstimator: Send + Sync {
    /// A short name for logs and the status bar.
    fn name(&self) -> &str;
    /// Decomposes linear RGB `image`.
    fn decompose(&self, image: &Rgb) -> Result<Intrinsic>;
}

/// TODO(helper): classical Retinex decomposition.
#[derive(Clone, Debug, Default)]
pub struct RetinexDecomposer;

impl IntrinsicEstimator for RetinexDecomposer {
    fn name(&self) -> &str {
        "classical color Retinex"
    }
    fn decompose(&self, image: &Rgb) -> Result<Intrinsic> {
        let shading = image.map(|p| p[0].max(p[1]).max(p[2]).max(1e-4));
        let albedo = image.zip_map(&shading, |p, s| [p[0] / s, p[1] / s, p[2] / s]);
        Ok(Intrinsic { albedo, shading })
    }
}
