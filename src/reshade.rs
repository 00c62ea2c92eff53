//! The re-shading stage (paper section 4.2): refines the composite's Lambertian
//! shading into realistic shading. Its inputs are the paper's nine channels.

use crate::buffer::{Normals, Plane, Rgb};
use crate::error::Result;

/// The nine input channels of the paper's re-shading network, at working resolution.
#[derive(Clone, Copy, Debug)]
pub struct ReshadeInput<'a> {
    /// Soft object mask `a` in [0,1].
    pub mask: &'a Plane,
    /// The composite with Lambertian shading, `A^c * S~c`, linear RGB.
    pub rgb: &'a Rgb,
    /// The composite Lambertian shading `S~c`.
    pub lambertian: &'a Plane,
    /// Camera-space normals.
    pub normals: &'a Normals,
    /// Relative depth in [0,1], larger = closer.
    pub depth: &'a Plane,
}

/// A method that turns the Lambertian composite shading into refined shading.
pub trait Reshader: Send + Sync {
    /// A short name for logs and the status bar.
    fn name(&self) -> &str;
    /// Refined composite shading, same size as the inputs.
    fn reshade(&self, input: &ReshadeInput<'_>) -> Result<Plane>;
}

/// No refinement: the Lambertian shading is passed through unchanged. This is
/// the honest built-in until a trained re-shading model is plugged in.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoReshade;

impl Reshader for NoReshade {
    fn name(&self) -> &str {
        "none (Lambertian passed through)"
    }

    fn reshade(&self, input: &ReshadeInput<'_>) -> Result<Plane> {
        Ok(input.lambertian.clone())
    }
}
