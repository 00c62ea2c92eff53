//! Decoded pixels kept in their stored precision, so the final composite can
//! copy every pixel outside the mask byte for byte and re-encode only the
//! pixels it changes.

use image::ImageBuffer;
use rayon::prelude::*;

use crate::buffer::{Plane, Rect, Rgb};
use crate::color::{encode_u16, Transfer};

/// Decoded pixels in their stored precision; L and LA are widened to RGB and RGBA.
#[derive(Clone, Debug)]
pub enum Raster {
    Rgb8(image::RgbImage),
    Rgba8(image::RgbaImage),
    Rgb16(ImageBuffer<image::Rgb<u16>, Vec<u16>>),
    Rgba16(ImageBuffer<image::Rgba<u16>, Vec<u16>>),
    /// Linear float (from EXR).
    Rgb32F(image::Rgb32FImage),
    /// Linear float with alpha (from EXR).
    Rgba32F(image::Rgba32FImage),
}

impl Raster {
    /// Width in pixels.
    #[must_use]
    pub fn width(&self) -> usize {
        match self {
            Raster::Rgb8(i) => i.width() as usize,
            Raster::Rgba8(i) => i.width() as usize,
            Raster::Rgb16(i) => i.width() as usize,
            Raster::Rgba16(i) => i.width() as usize,
            Raster::Rgb32F(i) => i.width() as usize,
            Raster::Rgba32F(i) => i.width() as usize,
        }
    }

    /// Height in pixels.
    #[must_use]
    pub fn height(&self) -> usize {
        match self {
            Raster::Rgb8(i) => i.height() as usize,
            Raster::Rgba8(i) => i.height() as usize,
            Raster::Rgb16(i) => i.height() as usize,
            Raster::Rgba16(i) => i.height() as usize,
            Raster::Rgb32F(i) => i.height() as usize,
            Raster::Rgba32F(i) => i.height() as usize,
        }
    }

    /// True for float (already linear) pixels.
    #[must_use]
    pub fn is_float(&self) -> bool {
        matches!(self, Raster::Rgb32F(_) | Raster::Rgba32F(_))
    }

    /// Bits per channel as stored: 8, 16 or 32.
    #[must_use]
    pub fn bit_depth(&self) -> u8 {
        match self {
            Raster::Rgb8(_) | Raster::Rgba8(_) => 8,
            Raster::Rgb16(_) | Raster::Rgba16(_) => 16,
            Raster::Rgb32F(_) | Raster::Rgba32F(_) => 32,
        }
    }

    /// Whole image as linear RGB.
    #[must_use]
    pub fn to_linear(&self, transfer: Transfer) -> Rgb {
        self.linear_region(
            Rect {
                x: 0,
                y: 0,
                width: self.width(),
                height: self.height(),
            },
            transfer,
        )
    }

    /// The pixels of `rect` as linear RGB (alpha ignored). `rect` must lie inside the image.
    #[must_use]
    pub fn linear_region(&self, rect: Rect, transfer: Transfer) -> Rgb {
        let w = rect.width;
        let mut out = Rgb::filled(rect.width, rect.height, [0.0; 3]);
        let lut8 = matches!(self, Raster::Rgb8(_) | Raster::Rgba8(_)).then(|| transfer.lut_u8());
        let lut16 =
            matches!(self, Raster::Rgb16(_) | Raster::Rgba16(_)).then(|| transfer.lut_u16());
        out.data
            .par_chunks_mut(w)
            .enumerate()
            .for_each(|(row, dst)| {
                let y = (rect.y + row) as u32;
                for (i, px) in dst.iter_mut().enumerate() {
                    let x = (rect.x + i) as u32;
                    *px = match self {
                        Raster::Rgb8(im) => lut_px(im.get_pixel(x, y).0, lut8.as_deref()),
                        Raster::Rgba8(im) => {
                            let p = im.get_pixel(x, y).0;
                            lut_px([p[0], p[1], p[2]], lut8.as_deref())
                        }
                        Raster::Rgb16(im) => lut_px(im.get_pixel(x, y).0, lut16.as_deref()),
                        Raster::Rgba16(im) => {
                            let p = im.get_pixel(x, y).0;
                            lut_px([p[0], p[1], p[2]], lut16.as_deref())
                        }
                        Raster::Rgb32F(im) => im.get_pixel(x, y).0,
                        Raster::Rgba32F(im) => {
                            let p = im.get_pixel(x, y).0;
                            [p[0], p[1], p[2]]
                        }
                    };
                }
            });
        out
    }

    /// The pixels of `rect` (which must lie inside the image) as a raster of
    /// the same storage type (a plain copy when `rect` is the whole image).
    #[must_use]
    pub fn crop(&self, rect: Rect) -> Raster {
        if (rect.x, rect.y, rect.width, rect.height) == (0, 0, self.width(), self.height()) {
            return self.clone();
        }
        let (x, y, w, h) = (
            rect.x as u32,
            rect.y as u32,
            rect.width as u32,
            rect.height as u32,
        );
        match self {
            Raster::Rgb8(i) => Raster::Rgb8(image::imageops::crop_imm(i, x, y, w, h).to_image()),
            Raster::Rgba8(i) => Raster::Rgba8(image::imageops::crop_imm(i, x, y, w, h).to_image()),
            Raster::Rgb16(i) => Raster::Rgb16(image::imageops::crop_imm(i, x, y, w, h).to_image()),
            Raster::Rgba16(i) => {
                Raster::Rgba16(image::imageops::crop_imm(i, x, y, w, h).to_image())
            }
            Raster::Rgb32F(i) => {
                Raster::Rgb32F(image::imageops::crop_imm(i, x, y, w, h).to_image())
            }
            Raster::Rgba32F(i) => {
                Raster::Rgba32F(image::imageops::crop_imm(i, x, y, w, h).to_image())
            }
        }
    }

    /// The alpha channel in \[0,1\], if the image has one.
    #[must_use]
    pub fn alpha(&self) -> Option<Plane> {
        let (w, h) = (self.width(), self.height());
        let data: Vec<f32> = match self {
            Raster::Rgba8(im) => im.pixels().map(|p| f32::from(p.0[3]) / 255.0).collect(),
            Raster::Rgba16(im) => im.pixels().map(|p| f32::from(p.0[3]) / 65535.0).collect(),
            Raster::Rgba32F(im) => im.pixels().map(|p| p.0[3].clamp(0.0, 1.0)).collect(),
            _ => return None,
        };
        Plane::from_vec(w, h, data)
    }
}

#[inline]
fn lut_px<T: Copy + Into<usize>>(p: [T; 3], lut: Option<&[f32]>) -> [f32; 3] {
    match lut {
        Some(l) => [l[p[0].into()], l[p[1].into()], l[p[2].into()]],
        None => [0.0; 3],
    }
}

impl Raster {
    /// Rewrites pixels of `rect` in linear light: `f(x, y, linear)` returns the
    /// new linear value, or `None` to leave the stored value untouched (so
    /// untouched pixels stay byte-identical). Alpha is never changed. Values
    /// are clamped to \[0,1\] for 8/16-bit storage and to >= 0 for float.
    pub fn modify_linear(
        &mut self,
        rect: Rect,
        transfer: Transfer,
        f: impl Fn(usize, usize, [f32; 3]) -> Option<[f32; 3]> + Sync,
    ) {
        let width = self.width();
        match self {
            Raster::Rgb8(im) => {
                let lut = transfer.lut_u8();
                let enc = crate::color::Encoder8::new(transfer);
                modify_rows(
                    im.as_mut(),
                    width,
                    3,
                    rect,
                    |v: u8| lut[v as usize],
                    |v| enc.encode(v),
                    &f,
                );
            }
            Raster::Rgba8(im) => {
                let lut = transfer.lut_u8();
                let enc = crate::color::Encoder8::new(transfer);
                modify_rows(
                    im.as_mut(),
                    width,
                    4,
                    rect,
                    |v: u8| lut[v as usize],
                    |v| enc.encode(v),
                    &f,
                );
            }
            Raster::Rgb16(im) => {
                let lut = transfer.lut_u16();
                modify_rows(
                    im.as_mut(),
                    width,
                    3,
                    rect,
                    |v: u16| lut[v as usize],
                    |v| encode_u16(transfer, v),
                    &f,
                );
            }
            Raster::Rgba16(im) => {
                let lut = transfer.lut_u16();
                modify_rows(
                    im.as_mut(),
                    width,
                    4,
                    rect,
                    |v: u16| lut[v as usize],
                    |v| encode_u16(transfer, v),
                    &f,
                );
            }
            Raster::Rgb32F(im) => modify_rows(
                im.as_mut(),
                width,
                3,
                rect,
                |v: f32| v,
                |v: f32| v.max(0.0),
                &f,
            ),
            Raster::Rgba32F(im) => modify_rows(
                im.as_mut(),
                width,
                4,
                rect,
                |v: f32| v,
                |v: f32| v.max(0.0),
                &f,
            ),
        }
    }

    /// An 8-bit RGB raster encoding linear `rgb` with `transfer` (used for generated scenes).
    #[must_use]
    pub fn from_linear_u8(rgb: &Rgb, transfer: Transfer) -> Raster {
        let enc = crate::color::Encoder8::new(transfer);
        let raw: Vec<u8> = rgb
            .data
            .par_iter()
            .flat_map_iter(|p| p.map(|v| enc.encode(v)))
            .collect();
        ImageBuffer::from_raw(rgb.width as u32, rgb.height as u32, raw).map_or_else(
            || Raster::Rgb8(image::RgbImage::new(rgb.width as u32, rgb.height as u32)),
            Raster::Rgb8,
        )
    }

    /// The pixels as an `image` crate image, for encoding.
    #[must_use]
    pub fn to_dynamic(&self) -> image::DynamicImage {
        match self {
            Raster::Rgb8(i) => image::DynamicImage::ImageRgb8(i.clone()),
            Raster::Rgba8(i) => image::DynamicImage::ImageRgba8(i.clone()),
            Raster::Rgb16(i) => image::DynamicImage::ImageRgb16(i.clone()),
            Raster::Rgba16(i) => image::DynamicImage::ImageRgba16(i.clone()),
            Raster::Rgb32F(i) => image::DynamicImage::ImageRgb32F(i.clone()),
            Raster::Rgba32F(i) => image::DynamicImage::ImageRgba32F(i.clone()),
        }
    }
}

fn modify_rows<T: Copy + Send + Sync>(
    raw: &mut [T],
    width: usize,
    channels: usize,
    rect: Rect,
    decode: impl Fn(T) -> f32 + Sync,
    encode: impl Fn(f32) -> T + Sync,
    f: &(impl Fn(usize, usize, [f32; 3]) -> Option<[f32; 3]> + Sync),
) {
    let stride = width * channels;
    raw.par_chunks_mut(stride)
        .enumerate()
        .skip(rect.y)
        .take(rect.height)
        .for_each(|(y, row)| {
            for x in rect.x..(rect.x + rect.width).min(width) {
                let px = &mut row[x * channels..x * channels + 3];
                let lin = [decode(px[0]), decode(px[1]), decode(px[2])];
                if let Some(new) = f(x, y, lin) {
                    for c in 0..3 {
                        px[c] = encode(new[c]);
                    }
                }
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn untouched_pixels_stay_identical_and_round_trip_is_exact() {
        let mut im = image::RgbImage::new(5, 4);
        for (i, p) in im.pixels_mut().enumerate() {
            *p = image::Rgb([(i * 13) as u8, (i * 29) as u8, (i * 7) as u8]);
        }
        let orig = im.clone();
        let mut r = Raster::Rgb8(im);
        let rect = Rect {
            x: 1,
            y: 1,
            width: 3,
            height: 2,
        };
        // Identity on the rect, doubling on one pixel.
        r.modify_linear(rect, Transfer::Srgb, |x, y, p| {
            if (x, y) == (2, 2) {
                Some(p.map(|v| v * 2.0))
            } else {
                Some(p)
            }
        });
        let Raster::Rgb8(out) = r else { panic!() };
        for (x, y, p) in out.enumerate_pixels() {
            if (x, y) != (2, 2) {
                assert_eq!(p, orig.get_pixel(x, y));
            }
        }
        assert_ne!(out.get_pixel(2, 2), orig.get_pixel(2, 2));
    }

    #[test]
    fn linear_region_matches_lut() {
        let rgb = Rgb::filled(3, 2, [0.5, 0.25, 0.0]);
        let r = Raster::from_linear_u8(&rgb, Transfer::Srgb);
        let back = r.to_linear(Transfer::Srgb);
        assert!((back.data[0][0] - 0.5).abs() < 0.005);
        assert_eq!(back.data[0][2], 0.0);
    }
}
