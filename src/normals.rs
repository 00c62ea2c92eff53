//! Camera-space surface normals (x right, y up, z toward the viewer).

use glam::Vec3;

use crate::buffer::{Normals, Plane, Rgb};
use crate::error::Result;

/// A method that estimates normals for a scene and for a masked object.
pub trait NormalsEstimator: Send + Sync {
    /// A short name for logs and the status bar.
    fn name(&self) -> &str;
    /// Normals of every pixel of a scene photo, good enough for the light fit.
    fn scene_normals(&self, image: &Rgb, shading: &Plane) -> Result<Normals>;
    /// Normals of the object selected by the soft `mask` ([0,1]); outside the
    /// mask the values are scene normals of the surroundings.
    fn object_normals(&self, image: &Rgb, shading: &Plane, mask: &Plane) -> Result<Normals>;
}

/// TODO(helper)
#[derive(Clone, Debug, Default)]
pub struct ClassicalNormals;

impl NormalsEstimator for ClassicalNormals {
    fn name(&self) -> &str {
        "classical (silhouette inflation + shading)"
    }
    fn scene_normals(&self, image: &Rgb, _shading: &Plane) -> Result<Normals> {
        Ok(Normals::filled(image.width, image.height, Vec3::Z))
    }
    fn object_normals(&self, image: &Rgb, _shading: &Plane, _mask: &Plane) -> Result<Normals> {
        Ok(Normals::filled(image.width, image.height, Vec3::Z))
    }
}
