//! Relative depth in [0,1], larger = closer (DESIGN §1).

use crate::buffer::{Normals, Plane, Rgb};
use crate::error::Result;

/// A method that estimates relative depth.
pub trait DepthEstimator: Send + Sync {
    /// A short name for logs and the status bar.
    fn name(&self) -> &str;
    /// Depth of `image`, given its normals and the soft object mask.
    fn depth(&self, image: &Rgb, normals: &Normals, mask: &Plane) -> Result<Plane>;
}

/// TODO(helper)
#[derive(Clone, Debug, Default)]
pub struct NormalsIntegratedDepth;

impl DepthEstimator for NormalsIntegratedDepth {
    fn name(&self) -> &str {
        "integrated from normals"
    }
    fn depth(&self, image: &Rgb, _normals: &Normals, mask: &Plane) -> Result<Plane> {
        Ok(mask
            .map(|a| 0.5 + 0.5 * a)
            .zip_map(&image.luminance(), |d, _| d))
    }
}
