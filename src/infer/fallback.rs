//! Falling back to the built-in stage when a model fails at run time (a
//! forward-pass error, NaN or infinite output, a wrong output shape): the
//! job goes on with the built-in and a warning is recorded in a shared
//! [`Warnings`] log that the CLI prints on stderr and the editor shows.

use std::sync::{Arc, Mutex};

use crate::buffer::{Normals, Plane, Rgb};
use crate::depth::DepthEstimator;
use crate::error::Result;
use crate::harmonize::{AlbedoEdit, AlbedoHarmonizer, AlbedoParts};
use crate::intrinsic::{Intrinsic, IntrinsicEstimator};
use crate::light::{LightEstimator, LightFit};
use crate::normals::NormalsEstimator;
use crate::reshade::{ReshadeInput, Reshader};

/// A thread-safe list of warnings; clones share the list. Identical
/// messages are kept once.
#[derive(Clone, Debug, Default)]
pub struct Warnings(Arc<Mutex<Vec<String>>>);

impl Warnings {
    /// Adds `message` unless it is already listed.
    pub fn push(&self, message: impl Into<String>) {
        let message = message.into();
        if let Ok(mut v) = self.0.lock() {
            if !v.contains(&message) {
                v.push(message);
            }
        }
    }

    /// Removes and returns every warning.
    #[must_use]
    pub fn drain(&self) -> Vec<String> {
        self.0
            .lock()
            .map(|mut v| std::mem::take(&mut *v))
            .unwrap_or_default()
    }

    /// A copy of the warnings, leaving them in place.
    #[must_use]
    pub fn snapshot(&self) -> Vec<String> {
        self.0.lock().map(|v| v.clone()).unwrap_or_default()
    }
}

/// A model-backed stage `primary` with the built-in `builtin` behind it.
pub struct Fallback<T: ?Sized> {
    primary: Arc<T>,
    builtin: Arc<T>,
    slot: &'static str,
    warnings: Warnings,
}

impl<T: ?Sized> Fallback<T> {
    /// `primary`, falling back to `builtin` for the `slot` named in warnings.
    pub fn new(primary: Arc<T>, builtin: Arc<T>, slot: &'static str, warnings: Warnings) -> Self {
        Self {
            primary,
            builtin,
            slot,
            warnings,
        }
    }

    fn note(&self, e: &crate::Error, builtin: &str) {
        self.warnings.push(format!(
            "{e} (the {} stage used its built-in, {builtin}, instead)",
            self.slot
        ));
    }
}

impl IntrinsicEstimator for Fallback<dyn IntrinsicEstimator> {
    fn name(&self) -> &str {
        self.primary.name()
    }

    fn decompose(&self, image: &Rgb) -> Result<Intrinsic> {
        self.primary.decompose(image).or_else(|e| {
            self.note(&e, self.builtin.name());
            self.builtin.decompose(image)
        })
    }
}

impl NormalsEstimator for Fallback<dyn NormalsEstimator> {
    fn name(&self) -> &str {
        self.primary.name()
    }

    fn scene_normals(&self, image: &Rgb, shading: &Plane) -> Result<Normals> {
        self.primary.scene_normals(image, shading).or_else(|e| {
            self.note(&e, self.builtin.name());
            self.builtin.scene_normals(image, shading)
        })
    }

    fn object_normals(&self, image: &Rgb, shading: &Plane, mask: &Plane) -> Result<Normals> {
        self.primary
            .object_normals(image, shading, mask)
            .or_else(|e| {
                self.note(&e, self.builtin.name());
                self.builtin.object_normals(image, shading, mask)
            })
    }
}

impl DepthEstimator for Fallback<dyn DepthEstimator> {
    fn name(&self) -> &str {
        self.primary.name()
    }

    fn depth(&self, image: &Rgb, normals: &Normals, mask: &Plane) -> Result<Plane> {
        self.primary.depth(image, normals, mask).or_else(|e| {
            self.note(&e, self.builtin.name());
            self.builtin.depth(image, normals, mask)
        })
    }
}

impl AlbedoHarmonizer for Fallback<dyn AlbedoHarmonizer> {
    fn name(&self) -> &str {
        self.primary.name()
    }

    fn estimate(&self, albedo: &Rgb, mask: &Plane, strength: f32) -> Result<AlbedoEdit> {
        self.primary.estimate(albedo, mask, strength).or_else(|e| {
            self.note(&e, self.builtin.name());
            self.builtin.estimate(albedo, mask, strength)
        })
    }

    /// The primary's (when it fails, its fallback's estimate is restricted
    /// to the same parts).
    fn default_parts(&self, rgb_shading: bool) -> AlbedoParts {
        self.primary.default_parts(rgb_shading)
    }
}

impl LightEstimator for Fallback<dyn LightEstimator> {
    fn name(&self) -> &str {
        self.primary.name()
    }

    fn estimate(
        &self,
        image: &Rgb,
        shading: &Plane,
        normals: &Normals,
        valid: &Plane,
    ) -> Result<LightFit> {
        self.primary
            .estimate(image, shading, normals, valid)
            .or_else(|e| {
                self.note(&e, self.builtin.name());
                self.builtin.estimate(image, shading, normals, valid)
            })
    }
}

impl Reshader for Fallback<dyn Reshader> {
    fn name(&self) -> &str {
        self.primary.name()
    }

    fn reshade(&self, input: &ReshadeInput<'_>) -> Result<Plane> {
        let (w, h) = (input.lambertian.width, input.lambertian.height);
        match self.primary.reshade(input) {
            Ok(p) if (p.width, p.height) == (w, h) && p.data.iter().all(|v| v.is_finite()) => Ok(p),
            Ok(_) => {
                let e = crate::Error::Reshade(format!(
                    "{} returned a wrong-sized or non-finite shading",
                    self.primary.name()
                ));
                self.note(&e, self.builtin.name());
                self.builtin.reshade(input)
            }
            Err(e) => {
                self.note(&e, self.builtin.name());
                self.builtin.reshade(input)
            }
        }
    }
}
