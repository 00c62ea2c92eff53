//! Lambertian shading of the object under the fitted light, composited onto
//! the background shading (paper section 4.1, DESIGN §1).
//!
//! Rendered model: `S~ = max(n . l, 0) + c`. The fit uses the unclamped
//! `n . l + c` (a linear least-squares problem); rendering clamps because a
//! surface facing away from the light receives no direct light, only ambient —
//! without the clamp the far side of an object would go darker than ambient,
//! even negative.

use rayon::prelude::*;

use crate::buffer::{Normals, Plane};
use crate::light::Light;

/// `max(n . l, 0) + c` per pixel.
#[must_use]
pub fn lambertian(normals: &Normals, light: &Light) -> Plane {
    normals.map(|n| n.dot(light.direction).max(0.0) + light.ambient)
}

/// The composite's Lambertian shading `S~c = a S~f + (1 - a) S^b` (paper eq. 3
/// applied to the object's Lambertian shading).
#[must_use]
pub fn lambertian_composite(
    normals: &Normals,
    light: &Light,
    mask: &Plane,
    background: &Plane,
) -> Plane {
    let mut out = Plane::filled(normals.width, normals.height, 0.0);
    out.data.par_iter_mut().enumerate().for_each(|(i, o)| {
        let a = mask.data[i];
        let s = normals.data[i].dot(light.direction).max(0.0) + light.ambient;
        *o = a * s + (1.0 - a) * background.data[i];
    });
    out
}

/// The colour of the composite's shading at a pixel of soft mask `a`: the
/// light's colour under the object (`light`, [`Light::tint_at`]), the
/// pixel's own shading colour around it (`own`, the decomposition's tint),
/// blended as paper eq. 3 blends the shading.
#[inline]
#[must_use]
pub fn composite_tint(a: f32, light: [f32; 3], own: [f32; 3]) -> [f32; 3] {
    [0, 1, 2].map(|k| a * light[k] + (1.0 - a) * own[k])
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use proptest::prelude::*;

    #[test]
    fn facing_away_gets_ambient_only() {
        let n = Normals::from_vec(2, 1, vec![Vec3::Z, -Vec3::Z]).unwrap();
        let s = lambertian(&n, &Light::new(Vec3::Z, 0.5, 0.1));
        assert_eq!(s.data, vec![0.6, 0.1]);
    }

    proptest! {
        #[test]
        fn composite_is_convex_blend(a in 0.0f32..=1.0, bg in 0.0f32..4.0, lz in 0.0f32..2.0, c in 0.0f32..1.0) {
            let n = Normals::filled(1, 1, Vec3::Z);
            let light = Light { direction: Vec3::new(0.0, 0.0, lz), ambient: c, ..Light::default() };
            let s = lambertian_composite(&n, &light, &Plane::filled(1, 1, a), &Plane::filled(1, 1, bg));
            let expect = a * (lz + c) + (1.0 - a) * bg;
            prop_assert!((s.data[0] - expect).abs() < 1e-5);
            prop_assert!(s.data[0] >= 0.0);
        }
    }
}
