//! Relative depth in \[0,1\], larger = closer (DESIGN §1).
//!
//! The built-in estimator integrates the normals' slope field: a surface
//! `z = h(x, row)` (z toward the viewer, rows down) has the normal
//! `normalize(-dh/dx, +dh/drow, 1)`, so `dh/dx = -nx/nz` and `dh/drow = +ny/nz`.

use rayon::prelude::*;

use crate::buffer::{Normals, Plane, Rgb};
use crate::error::{Error, Result};

/// A method that estimates relative depth.
pub trait DepthEstimator: Send + Sync {
    /// A short name for logs and the status bar.
    fn name(&self) -> &str;
    /// Depth of `image`, given its normals and the soft object mask.
    fn depth(&self, image: &Rgb, normals: &Normals, mask: &Plane) -> Result<Plane>;
}

/// Depth by least-squares integration of the normals ([`crate::poisson`]).
///
/// The surroundings and the object are integrated separately: the background
/// from the normals outside the mask (slopes inside it set to 0, so the hole
/// is filled smoothly), the object from the normals inside it (slopes outside
/// set to 0, so its rim sits at level 0). The object is then placed in front:
/// `depth = bg + a (object - its rim level + margin)`, with `margin`
/// ([`OBJECT_MARGIN`](Self::OBJECT_MARGIN) times the background's depth range)
/// — an object pasted into a photo is assumed to stand in front of what it
/// covers. Assumes an orthographic view and continuous surfaces within each
/// part: depth steps between background surfaces cannot be seen in normals,
/// and slopes are clamped (`nz >=` [`MIN_NZ`](Self::MIN_NZ)), so silhouettes are rounded off.
/// The result is normalised to \[0,1\]; a flat result is 0.5 everywhere.
#[derive(Clone, Copy, Debug, Default)]
pub struct NormalsIntegratedDepth;

impl NormalsIntegratedDepth {
    /// Smallest `nz` used in the slope `-nx/nz` (limits slopes near silhouettes).
    pub const MIN_NZ: f32 = 0.1;
    /// Gap between the object's rim and the background behind it, as a
    /// fraction of the background's depth range (of the object's when the
    /// background is flat).
    pub const OBJECT_MARGIN: f32 = 0.05;
}

impl NormalsIntegratedDepth {
    /// Height field (pixels toward the viewer, mean 0) of the normals where
    /// `keep(mask value)` holds; slopes elsewhere are 0.
    fn integrate(
        &self,
        normals: &Normals,
        mask: &Plane,
        keep: impl Fn(f32) -> bool + Sync,
    ) -> Plane {
        let (w, h) = (normals.width, normals.height);
        let min_nz = Self::MIN_NZ;
        let slope = |n: glam::Vec3| {
            if !n.is_finite() {
                return (0.0, 0.0);
            }
            let nz = n.z.max(min_nz);
            let lim = 1.0 / min_nz;
            ((-n.x / nz).clamp(-lim, lim), (n.y / nz).clamp(-lim, lim))
        };
        let ok = |i: usize| {
            let a = mask.data[i];
            keep(if a.is_finite() { a } else { 0.0 })
        };
        let mut gx = Plane::filled(w, h, 0.0);
        let mut gy = Plane::filled(w, h, 0.0);
        gx.data
            .par_chunks_mut(w.max(1))
            .zip(gy.data.par_chunks_mut(w.max(1)))
            .enumerate()
            .for_each(|(y, (rx, ry))| {
                for x in 0..w {
                    let i = y * w + x;
                    if x + 1 < w && ok(i) && ok(i + 1) {
                        // Average of the two pixels' slopes: the forward difference.
                        rx[x] = 0.5 * (slope(normals.data[i]).0 + slope(normals.data[i + 1]).0);
                    }
                    if y + 1 < h && ok(i) && ok(i + w) {
                        ry[x] = 0.5 * (slope(normals.data[i]).1 + slope(normals.data[i + w]).1);
                    }
                }
            });
        crate::poisson::integrate_gradients(&gx, &gy)
    }
}

impl DepthEstimator for NormalsIntegratedDepth {
    fn name(&self) -> &str {
        "integrated from normals"
    }

    fn depth(&self, image: &Rgb, normals: &Normals, mask: &Plane) -> Result<Plane> {
        let (w, h) = (image.width, image.height);
        for (what, size) in [
            ("normals", (normals.width, normals.height)),
            ("mask", (mask.width, mask.height)),
        ] {
            if size != (w, h) {
                return Err(Error::Invalid(format!(
                    "{what} is {}x{} but the image is {w}x{h}",
                    size.0, size.1
                )));
            }
        }
        if w == 0 || h == 0 {
            return Ok(Plane::filled(w, h, 0.5));
        }
        let alpha = mask.map(|a| {
            if a.is_finite() {
                a.clamp(0.0, 1.0)
            } else {
                0.0
            }
        });
        let has_object = alpha.data.iter().any(|&a| a > 0.5);
        let has_background = alpha.data.iter().any(|&a| a <= 0.5);
        let bg = if has_background {
            self.integrate(normals, &alpha, |a| a <= 0.5)
        } else {
            Plane::filled(w, h, 0.0)
        };
        let mut depth = bg.clone();
        if has_object {
            let obj = self.integrate(normals, &alpha, |a| a > 0.5);
            // Rim level: the object's height on its outermost inside pixels.
            let mut rim = (0.0f64, 0usize);
            let (mut omin, mut omax) = (f32::INFINITY, f32::NEG_INFINITY);
            for y in 0..h {
                for x in 0..w {
                    if alpha.get(x, y) <= 0.5 {
                        continue;
                    }
                    let v = obj.get(x, y);
                    omin = omin.min(v);
                    omax = omax.max(v);
                    let edge =
                        [(-1isize, 0isize), (1, 0), (0, -1), (0, 1)]
                            .iter()
                            .any(|&(dx, dy)| {
                                alpha.get_clamped(x as isize + dx, y as isize + dy) <= 0.5
                            });
                    if edge {
                        rim = (rim.0 + f64::from(v), rim.1 + 1);
                    }
                }
            }
            let rim_level = if rim.1 > 0 {
                (rim.0 / rim.1 as f64) as f32
            } else {
                omin
            };
            let (bmin, bmax) = bg.min_max();
            let range = if bmax - bmin > 1e-6 {
                bmax - bmin
            } else {
                (omax - omin).max(0.0)
            };
            let margin = Self::OBJECT_MARGIN * range;
            depth = bg
                .zip_map(&obj, |b, o| (b, o))
                .zip_map(&alpha, |(b, o), a| {
                    b + a * ((o - rim_level).max(0.0) + margin)
                });
        }
        let (lo, hi) = depth.min_max();
        if !lo.is_finite() || !hi.is_finite() || hi - lo <= 1e-6 {
            return Ok(Plane::filled(w, h, 0.5));
        }
        Ok(depth.map(|d| ((d - lo) / (hi - lo)).clamp(0.0, 1.0)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::normals::{ClassicalNormals, NormalsEstimator};
    use glam::Vec3;

    fn disc(w: usize, h: usize, r: f32) -> Plane {
        let mut m = Plane::filled(w, h, 0.0);
        for y in 0..h {
            for x in 0..w {
                let d = ((x as f32 + 0.5 - w as f32 / 2.0).powi(2)
                    + (y as f32 + 0.5 - h as f32 / 2.0).powi(2))
                .sqrt();
                m.set(x, y, (r - d + 0.5).clamp(0.0, 1.0));
            }
        }
        m
    }

    #[test]
    fn disc_centre_is_closer_than_its_rim_and_the_background() {
        let (w, h) = (80, 60);
        let m = disc(w, h, 20.0);
        let img = Rgb::filled(w, h, [0.4; 3]);
        let s = Plane::filled(w, h, 0.4);
        let n = ClassicalNormals::default()
            .object_normals(&img, &s, &m)
            .unwrap();
        let d = NormalsIntegratedDepth.depth(&img, &n, &m).unwrap();
        assert!(d
            .data
            .iter()
            .all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
        let centre = d.get(40, 30);
        let rim = d.get(40 + 18, 30);
        let bg = d.get(2, 2);
        assert!(centre > rim + 0.2, "centre {centre} rim {rim}");
        assert!(rim > bg, "rim {rim} bg {bg}");
        assert!((centre - 1.0).abs() < 1e-3);
    }

    #[test]
    fn slope_signs_follow_the_conventions() {
        // A plane whose normal points up (camera y): it rises toward the bottom
        // rows (a floor seen from above comes closer downward).
        let (w, h) = (20, 16);
        let floor = Normals::filled(w, h, Vec3::new(0.0, 0.8, 0.6));
        let none = Plane::filled(w, h, 0.0);
        let img = Rgb::filled(w, h, [0.4; 3]);
        let e = NormalsIntegratedDepth;
        let d = e.depth(&img, &floor, &none).unwrap();
        assert!(d.get(5, h - 1) > d.get(5, 0) + 0.9);
        // A plane whose normal points right rises toward the left.
        let right = Normals::filled(w, h, Vec3::new(0.6, 0.0, 0.8));
        let d = e.depth(&img, &right, &none).unwrap();
        assert!(d.get(0, 5) > d.get(w - 1, 5) + 0.9);
    }

    #[test]
    fn constant_and_degenerate_inputs() {
        let e = NormalsIntegratedDepth;
        for (w, h) in [(0, 0), (1, 1), (5, 1), (1, 5), (12, 9)] {
            let img = Rgb::filled(w, h, [0.4; 3]);
            let n = Normals::filled(w, h, Vec3::Z);
            for a in [0.0, 1.0, 0.6] {
                let d = e.depth(&img, &n, &Plane::filled(w, h, a)).unwrap();
                assert!(d.data.iter().all(|&v| v == 0.5), "{w}x{h} a={a}");
            }
        }
        let img = Rgb::filled(6, 6, [0.4; 3]);
        let n = Normals::filled(6, 6, Vec3::new(f32::NAN, 0.0, 0.0));
        let d = e.depth(&img, &n, &Plane::filled(6, 6, f32::NAN)).unwrap();
        assert!(d.data.iter().all(|v| v.is_finite()));
        assert!(e.depth(&img, &n, &Plane::filled(2, 2, 0.0)).is_err());
    }
}
