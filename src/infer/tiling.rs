//! Planar tensors and the size rules of models: padding to a multiple of
//! 32 (or whatever the slot needs) by edge replication, cropping back, and
//! running a model over overlapping tiles so large inputs never reach it whole.

use crate::buffer::{Image, Plane};
use crate::error::Result;
use crate::resample::resize_plane;

/// A planar `f32` tensor `[channels, height, width]` (NCHW without the batch axis).
#[derive(Clone, Debug, PartialEq)]
pub struct Planar {
    pub channels: usize,
    pub height: usize,
    pub width: usize,
    /// `channels * height * width` values, channel-major.
    pub data: Vec<f32>,
}

/// `v` rounded up to a multiple of `m` (`m = 0` or 1: unchanged), at least `m`.
#[must_use]
pub fn round_up(v: usize, m: usize) -> usize {
    if m <= 1 {
        v.max(1)
    } else {
        v.max(1).div_ceil(m) * m
    }
}

impl Planar {
    /// Wraps `data`; `None` when its length is not `channels * height * width`.
    #[must_use]
    pub fn new(channels: usize, height: usize, width: usize, data: Vec<f32>) -> Option<Self> {
        (data.len() == channels * height * width).then_some(Self {
            channels,
            height,
            width,
            data,
        })
    }

    /// The tensor mirrored left to right (every channel's rows reversed).
    #[must_use]
    pub fn mirrored(&self) -> Self {
        let mut data = self.data.clone();
        if self.width > 0 {
            for row in data.chunks_exact_mut(self.width) {
                row.reverse();
            }
        }
        Self { data, ..*self }
    }

    /// Channel `c` as a slice of `height * width` values.
    #[must_use]
    pub fn channel(&self, c: usize) -> &[f32] {
        let n = self.height * self.width;
        &self.data[c * n..(c + 1) * n]
    }

    /// Channel `c` as a [`Plane`].
    #[must_use]
    pub fn plane(&self, c: usize) -> Plane {
        Image {
            width: self.width,
            height: self.height,
            data: self.channel(c).to_vec(),
        }
    }

    /// Stacks planes of equal size into one tensor.
    #[must_use]
    pub fn from_planes(planes: &[Plane]) -> Self {
        let (w, h) = planes.first().map_or((0, 0), |p| (p.width, p.height));
        let mut data = Vec::with_capacity(planes.len() * w * h);
        for p in planes {
            data.extend_from_slice(&p.data);
        }
        Self {
            channels: planes.len(),
            height: h,
            width: w,
            data,
        }
    }

    /// Extended to `width x height` (each at least the current size) by
    /// replicating the last column and row: no artificial edge for the model to see.
    #[must_use]
    pub fn pad_edges(&self, width: usize, height: usize) -> Self {
        let (w, h) = (self.width, self.height);
        if (width, height) == (w, h) || w == 0 || h == 0 {
            return self.clone();
        }
        let mut data = Vec::with_capacity(self.channels * width * height);
        for c in 0..self.channels {
            let src = self.channel(c);
            for y in 0..height {
                let row = &src[y.min(h - 1) * w..y.min(h - 1) * w + w];
                data.extend_from_slice(row);
                let last = row[w - 1];
                data.extend(std::iter::repeat_n(last, width.saturating_sub(w)));
            }
        }
        Self {
            channels: self.channels,
            height,
            width: width.max(w),
            data,
        }
    }

    /// The `width x height` window at `(x, y)`, clipped to the tensor.
    #[must_use]
    pub fn crop(&self, x: usize, y: usize, width: usize, height: usize) -> Self {
        let x = x.min(self.width);
        let y = y.min(self.height);
        let width = width.min(self.width - x);
        let height = height.min(self.height - y);
        let mut data = Vec::with_capacity(self.channels * width * height);
        for c in 0..self.channels {
            let src = self.channel(c);
            for row in y..y + height {
                data.extend_from_slice(&src[row * self.width + x..row * self.width + x + width]);
            }
        }
        Self {
            channels: self.channels,
            height,
            width,
            data,
        }
    }

    /// Every channel resized to `width x height` (bilinear, antialiased when shrinking).
    #[must_use]
    pub fn resize(&self, width: usize, height: usize) -> Self {
        if (width, height) == (self.width, self.height) {
            return self.clone();
        }
        let planes: Vec<Plane> = (0..self.channels)
            .map(|c| resize_plane(&self.plane(c), width, height))
            .collect();
        Self::from_planes(&planes)
    }

    /// Whether every value is finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        self.data.iter().all(|v| v.is_finite())
    }
}

/// Tile origins along one axis of length `len`: tiles of `tile` that
/// overlap by at least `overlap`, the last one flush with the end.
fn tile_starts(len: usize, tile: usize, overlap: usize) -> Vec<usize> {
    if len <= tile {
        return vec![0];
    }
    let step = tile.saturating_sub(overlap).max(1);
    let mut v: Vec<usize> = (0..)
        .map(|i| i * step)
        .take_while(|&s| s + tile < len)
        .collect();
    v.push(len - tile);
    v.dedup();
    v
}

/// Blending weight of a tile pixel at offset `i` of `n`: a ramp over
/// `overlap` pixels at each edge (never 0), so overlapping tiles cross-fade.
fn ramp(i: usize, n: usize, overlap: usize) -> f32 {
    let d = (i + 1).min(n - i) as f32;
    (d / (overlap.max(1) as f32)).min(1.0)
}

/// Runs `f` over `input` in `tile x tile` windows overlapping by `overlap`
/// pixels and cross-fades the results (each window is passed as is; `f`
/// pads it). `f` must return a tensor of the window's size; every call
/// must return the same channel count. Inputs no larger than `tile` are
/// passed whole.
pub fn run_tiled(
    input: &Planar,
    tile: usize,
    overlap: usize,
    mut f: impl FnMut(&Planar) -> Result<Planar>,
) -> Result<Planar> {
    if tile == 0 || (input.width <= tile && input.height <= tile) {
        return f(input);
    }
    let (w, h) = (input.width, input.height);
    let xs = tile_starts(w, tile, overlap);
    let ys = tile_starts(h, tile, overlap);
    let mut acc: Vec<f32> = Vec::new();
    let mut weight = vec![0.0f32; w * h];
    let mut channels = 0;
    for &y0 in &ys {
        for &x0 in &xs {
            let window = input.crop(x0, y0, tile, tile);
            let out = f(&window)?;
            let out = if (out.width, out.height) == (window.width, window.height) {
                out
            } else {
                out.resize(window.width, window.height)
            };
            if acc.is_empty() {
                channels = out.channels;
                acc = vec![0.0; channels * w * h];
            }
            let (tw, th) = (window.width, window.height);
            for ty in 0..th {
                let wy = ramp(ty, th, overlap);
                for tx in 0..tw {
                    let wt = wy * ramp(tx, tw, overlap);
                    let i = (y0 + ty) * w + x0 + tx;
                    weight[i] += wt;
                    for c in 0..channels.min(out.channels) {
                        acc[c * w * h + i] += wt * out.data[c * tw * th + ty * tw + tx];
                    }
                }
            }
        }
    }
    for c in 0..channels {
        for i in 0..w * h {
            acc[c * w * h + i] /= weight[i].max(1e-12);
        }
    }
    Ok(Planar {
        channels,
        height: h,
        width: w,
        data: acc,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp_tensor(c: usize, h: usize, w: usize) -> Planar {
        let data = (0..c * h * w).map(|i| i as f32).collect();
        Planar::new(c, h, w, data).unwrap()
    }

    #[test]
    fn mirroring_reverses_every_row_of_every_channel() {
        let t = ramp_tensor(2, 2, 3);
        let m = t.mirrored();
        assert_eq!((m.channels, m.height, m.width), (2, 2, 3));
        assert_eq!(
            m.data,
            [2.0, 1.0, 0.0, 5.0, 4.0, 3.0, 8.0, 7.0, 6.0, 11.0, 10.0, 9.0]
        );
        assert_eq!(m.mirrored(), t);
    }

    #[test]
    fn round_up_rule() {
        assert_eq!(round_up(1, 32), 32);
        assert_eq!(round_up(32, 32), 32);
        assert_eq!(round_up(33, 32), 64);
        assert_eq!(round_up(0, 1), 1);
        assert_eq!(round_up(518, 14), 518);
    }

    #[test]
    fn pad_replicates_edges_and_crop_restores() {
        let t = ramp_tensor(2, 3, 5);
        let p = t.pad_edges(32, 32);
        assert_eq!((p.channels, p.height, p.width), (2, 32, 32));
        // Last column and row replicated.
        assert_eq!(p.data[31], t.data[4]);
        assert_eq!(p.data[31 * 32], t.data[2 * 5]);
        assert_eq!(p.data[32 * 32 + 31 * 32 + 31], t.data[15 + 14]);
        assert_eq!(p.crop(0, 0, 5, 3), t);
    }

    #[test]
    fn tiles_cover_and_blend_exactly() {
        // An identity "model" must give back the input through any tiling.
        let t = ramp_tensor(1, 70, 100);
        let out = run_tiled(&t, 32, 8, |w| Ok(w.clone())).unwrap();
        assert_eq!((out.width, out.height), (100, 70));
        for (a, b) in out.data.iter().zip(&t.data) {
            assert!((a - b).abs() < 1e-3 * b.abs().max(1.0), "{a} vs {b}");
        }
        assert_eq!(tile_starts(100, 32, 8), vec![0, 24, 48, 68]);
        assert_eq!(tile_starts(20, 32, 8), vec![0]);
    }

    #[test]
    fn tiles_never_exceed_the_tile_size() {
        let t = ramp_tensor(3, 200, 130);
        let mut largest = 0;
        run_tiled(&t, 64, 16, |w| {
            largest = largest.max(w.width * w.height);
            Ok(w.crop(0, 0, w.width, w.height))
        })
        .unwrap();
        assert!(largest <= 64 * 64);
    }
}
