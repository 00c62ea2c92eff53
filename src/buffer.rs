//! Image buffers used by every stage: a row-major grid of `T` (`f32` planes,
//! `[f32; 3]` linear RGB, `Vec3` normals).

use glam::Vec3;

/// A row-major image of `T` with a width and a height in pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Image<T> {
    pub width: usize,
    pub height: usize,
    pub data: Vec<T>,
}

/// One channel of `f32` (shading, mask, depth).
pub type Plane = Image<f32>;
/// Linear RGB, `f32` per channel.
pub type Rgb = Image<[f32; 3]>;
/// Unit camera-space normals (x right, y up, z toward the viewer).
pub type Normals = Image<Vec3>;

impl<T: Copy + Send + Sync> Image<T> {
    /// An image filled with `value`.
    #[must_use]
    pub fn filled(width: usize, height: usize, value: T) -> Self {
        Self {
            width,
            height,
            data: vec![value; width * height],
        }
    }

    /// Wraps `data`; `None` when its length is not `width * height`.
    #[must_use]
    pub fn from_vec(width: usize, height: usize, data: Vec<T>) -> Option<Self> {
        (data.len() == width * height).then_some(Self {
            width,
            height,
            data,
        })
    }

    /// Number of pixels.
    #[must_use]
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True when the image has no pixels.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The pixel at column `x`, row `y` (row 0 at the top).
    #[inline]
    #[must_use]
    pub fn get(&self, x: usize, y: usize) -> T {
        self.data[y * self.width + x]
    }

    /// The pixel at `(x, y)` with coordinates clamped to the image.
    #[inline]
    #[must_use]
    pub fn get_clamped(&self, x: isize, y: isize) -> T {
        let x = x.clamp(0, self.width as isize - 1) as usize;
        let y = y.clamp(0, self.height as isize - 1) as usize;
        self.data[y * self.width + x]
    }

    /// Sets the pixel at `(x, y)`.
    #[inline]
    pub fn set(&mut self, x: usize, y: usize, v: T) {
        self.data[y * self.width + x] = v;
    }

    /// A new image with `f` applied to every pixel (in parallel).
    #[must_use]
    pub fn map<U: Copy + Send + Sync>(&self, f: impl Fn(T) -> U + Sync + Send) -> Image<U> {
        use rayon::prelude::*;
        Image {
            width: self.width,
            height: self.height,
            data: self.data.par_iter().map(|&v| f(v)).collect(),
        }
    }

    /// A new image from `f(self, other)` per pixel; both must have the same size.
    #[must_use]
    pub fn zip_map<U: Copy + Send + Sync, V: Copy + Send + Sync>(
        &self,
        other: &Image<U>,
        f: impl Fn(T, U) -> V + Sync + Send,
    ) -> Image<V> {
        use rayon::prelude::*;
        assert_eq!(
            (self.width, self.height),
            (other.width, other.height),
            "zip_map: size mismatch"
        );
        Image {
            width: self.width,
            height: self.height,
            data: self
                .data
                .par_iter()
                .zip(other.data.par_iter())
                .map(|(&a, &b)| f(a, b))
                .collect(),
        }
    }

    /// The sub-image at `rect`, which must lie inside the image.
    #[must_use]
    pub fn crop(&self, rect: Rect) -> Self {
        let mut data = Vec::with_capacity(rect.width * rect.height);
        for y in rect.y..rect.y + rect.height {
            let row = y * self.width;
            data.extend_from_slice(&self.data[row + rect.x..row + rect.x + rect.width]);
        }
        Self {
            width: rect.width,
            height: rect.height,
            data,
        }
    }
}

impl Plane {
    /// Mean of the values where `weight > 0`, weighted; `None` when the weights sum to zero.
    #[must_use]
    pub fn weighted_mean(&self, weight: &Plane) -> Option<f32> {
        let (mut s, mut w) = (0.0f64, 0.0f64);
        for (&v, &a) in self.data.iter().zip(&weight.data) {
            s += f64::from(v) * f64::from(a);
            w += f64::from(a);
        }
        (w > 0.0).then(|| (s / w) as f32)
    }

    /// The smallest and largest value.
    #[must_use]
    pub fn min_max(&self) -> (f32, f32) {
        self.data
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            })
    }
}

impl Rgb {
    /// Rec. 709 luminance of each pixel.
    #[must_use]
    pub fn luminance(&self) -> Plane {
        self.map(crate::color::luminance)
    }

    /// Splits into three planes.
    #[must_use]
    pub fn channel(&self, c: usize) -> Plane {
        self.map(|p| p[c])
    }
}

/// An axis-aligned pixel rectangle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Rect {
    pub x: usize,
    pub y: usize,
    pub width: usize,
    pub height: usize,
}

impl Rect {
    /// The rectangle grown by `margin` pixels on each side, clipped to `width x height`.
    #[must_use]
    pub fn expanded(self, margin: usize, width: usize, height: usize) -> Rect {
        let x0 = self.x.saturating_sub(margin);
        let y0 = self.y.saturating_sub(margin);
        let x1 = (self.x + self.width + margin).min(width);
        let y1 = (self.y + self.height + margin).min(height);
        Rect {
            x: x0,
            y: y0,
            width: x1 - x0,
            height: y1 - y0,
        }
    }

    /// The parts of `self` outside `other`, as at most four disjoint
    /// rectangles (bands above and below, then left and right of the
    /// overlap); `self` alone when they do not overlap. Lets the editor
    /// rewrite only the pixels a new region does not cover.
    #[must_use]
    pub fn minus(self, other: Rect) -> Vec<Rect> {
        let (ax1, ay1) = (self.x + self.width, self.y + self.height);
        let (bx1, by1) = (other.x + other.width, other.y + other.height);
        let (ix0, iy0) = (self.x.max(other.x), self.y.max(other.y));
        let (ix1, iy1) = (ax1.min(bx1), ay1.min(by1));
        if ix0 >= ix1 || iy0 >= iy1 {
            return if self.width > 0 && self.height > 0 {
                vec![self]
            } else {
                Vec::new()
            };
        }
        let bands = [
            (self.x, self.y, self.width, iy0 - self.y),
            (self.x, iy1, self.width, ay1 - iy1),
            (self.x, iy0, ix0 - self.x, iy1 - iy0),
            (ix1, iy0, ax1 - ix1, iy1 - iy0),
        ];
        bands
            .into_iter()
            .filter(|&(_, _, w, h)| w > 0 && h > 0)
            .map(|(x, y, width, height)| Rect {
                x,
                y,
                width,
                height,
            })
            .collect()
    }
}

/// The bounding box of the pixels where `mask > threshold`; `None` if there are none.
#[must_use]
pub fn bounding_box(mask: &Plane, threshold: f32) -> Option<Rect> {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for y in 0..mask.height {
        for x in 0..mask.width {
            if mask.get(x, y) > threshold {
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x);
                y1 = y1.max(y);
            }
        }
    }
    (x0 != usize::MAX).then(|| Rect {
        x: x0,
        y: y0,
        width: x1 - x0 + 1,
        height: y1 - y0 + 1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_and_bbox() {
        let mut m = Plane::filled(6, 5, 0.0);
        m.set(2, 1, 1.0);
        m.set(4, 3, 0.5);
        let r = bounding_box(&m, 0.0).unwrap();
        assert_eq!(
            r,
            Rect {
                x: 2,
                y: 1,
                width: 3,
                height: 3
            }
        );
        let c = m.crop(r);
        assert_eq!((c.width, c.height), (3, 3));
        assert_eq!(c.get(0, 0), 1.0);
        assert_eq!(c.get(2, 2), 0.5);
        assert_eq!(
            r.expanded(2, 6, 5),
            Rect {
                x: 0,
                y: 0,
                width: 6,
                height: 5
            }
        );
        assert!(bounding_box(&Plane::filled(3, 3, 0.0), 0.0).is_none());
    }

    /// `minus` covers exactly the pixels of `a` outside `b`, each once.
    #[test]
    fn rect_minus_covers_the_difference_once() {
        let r = |x, y, width, height| Rect {
            x,
            y,
            width,
            height,
        };
        let a = r(2, 3, 10, 8);
        for b in [
            r(4, 5, 3, 2),
            r(0, 0, 5, 5),
            r(8, 0, 20, 20),
            r(20, 20, 2, 2),
            r(0, 0, 30, 30),
            a,
        ] {
            let parts = a.minus(b);
            for y in 0..16 {
                for x in 0..16 {
                    let inside =
                        |q: &Rect| x >= q.x && x < q.x + q.width && y >= q.y && y < q.y + q.height;
                    let want = usize::from(inside(&a) && !inside(&b));
                    assert_eq!(
                        parts.iter().filter(|q| inside(q)).count(),
                        want,
                        "{b:?} at ({x}, {y})"
                    );
                }
            }
        }
        assert!(r(1, 1, 0, 4).minus(r(9, 9, 1, 1)).is_empty());
    }
}
