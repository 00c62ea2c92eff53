//! Decoding image and mask files into pixels the pipeline can use.
//!
//! Formats: PNG, JPEG, TIFF, WebP (8/16-bit) and OpenEXR (float, linear). EXIF
//! orientation is applied. Decoder limits refuse decompression bombs before any
//! pixel is allocated. The original pixels are kept in a [`Raster`] so the final
//! composite can copy every pixel outside the mask byte for byte.

use std::io::{BufRead, Cursor, Seek};
use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageDecoder, ImageError, ImageReader};

use crate::buffer::Plane;
use crate::error::{Error, Result};
pub use crate::raster::Raster;

/// Limits applied to every decode (DESIGN §7: no decompression bombs).
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Largest accepted width or height, in pixels.
    pub max_side: u32,
    /// Largest allocation the decoder may make, in bytes.
    pub max_alloc: u64,
}

impl Default for Limits {
    /// 30 000 px per side and 2 GiB: a 100 MP 16-bit RGBA image still opens.
    fn default() -> Self {
        Self {
            max_side: 30_000,
            max_alloc: 2 << 30,
        }
    }
}

/// Opens and decodes `path` with `limits`, applying EXIF orientation.
pub fn decode_image(path: &Path, limits: Limits) -> Result<DynamicImage> {
    let reader = ImageReader::open(path)
        .map_err(|io| Error::Read {
            path: path.to_owned(),
            io,
        })?
        .with_guessed_format()
        .map_err(|io| Error::Read {
            path: path.to_owned(),
            io,
        })?;
    decode_reader(reader, path, limits)
}

/// Decodes an image held in memory (`name` for messages) exactly as
/// [`decode_image`] decodes a file: format from the content, same limits.
pub fn decode_bytes(bytes: &[u8], name: &Path, limits: Limits) -> Result<DynamicImage> {
    let reader = ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|io| Error::Read {
            path: name.to_owned(),
            io,
        })?;
    decode_reader(reader, name, limits)
}

fn decode_reader<R: BufRead + Seek>(
    mut reader: ImageReader<R>,
    path: &Path,
    limits: Limits,
) -> Result<DynamicImage> {
    let mut l = image::Limits::default();
    l.max_image_width = Some(limits.max_side);
    l.max_image_height = Some(limits.max_side);
    l.max_alloc = Some(limits.max_alloc);
    reader.limits(l.clone());
    let mut decoder = reader.into_decoder().map_err(|e| image_error(path, e))?;
    let (w, h) = decoder.dimensions();
    if w == 0 || h == 0 {
        return Err(Error::Empty {
            path: path.to_owned(),
            width: w,
            height: h,
        });
    }
    // `into_decoder` checks the dimensions only; the pixel buffer that
    // `from_decoder` allocates is checked against `max_alloc` here, before it
    // exists (as `ImageReader::decode` does).
    l.reserve(decoder.total_bytes())
        .map_err(|e| image_error(path, e))?;
    let orientation = decoder
        .orientation()
        .unwrap_or(image::metadata::Orientation::NoTransforms);
    let mut img = DynamicImage::from_decoder(decoder).map_err(|e| image_error(path, e))?;
    img.apply_orientation(orientation);
    Ok(img)
}

fn image_error(path: &Path, e: ImageError) -> Error {
    let path = path.to_owned();
    match e {
        ImageError::Limits(l) => Error::TooLarge {
            path,
            reason: l.to_string(),
        },
        ImageError::IoError(source) => {
            if source.kind() == std::io::ErrorKind::UnexpectedEof {
                Error::Decode {
                    path,
                    reason: "truncated file".into(),
                }
            } else {
                Error::Read { path, io: source }
            }
        }
        ImageError::Unsupported(u) => Error::Decode {
            path,
            reason: format!("unsupported: {u}"),
        },
        other => Error::Decode {
            path,
            reason: other.to_string(),
        },
    }
}

/// Decodes a colour image into a [`Raster`], refusing NaN, infinite or negative floats.
pub fn load_raster(path: &Path, limits: Limits) -> Result<Raster> {
    raster_from(decode_image(path, limits)?, path)
}

/// [`load_raster`] for an image held in memory (`name` for messages).
pub fn raster_from_bytes(bytes: &[u8], name: &Path, limits: Limits) -> Result<Raster> {
    raster_from(decode_bytes(bytes, name, limits)?, name)
}

fn raster_from(img: DynamicImage, path: &Path) -> Result<Raster> {
    let has_alpha = img.color().has_alpha();
    let raster = match img {
        DynamicImage::ImageRgb8(i) => Raster::Rgb8(i),
        DynamicImage::ImageRgba8(i) => Raster::Rgba8(i),
        DynamicImage::ImageRgb16(i) => Raster::Rgb16(i),
        DynamicImage::ImageRgba16(i) => Raster::Rgba16(i),
        DynamicImage::ImageRgb32F(i) => Raster::Rgb32F(i),
        DynamicImage::ImageRgba32F(i) => Raster::Rgba32F(i),
        DynamicImage::ImageLuma16(_) | DynamicImage::ImageLumaA16(_) => {
            if has_alpha {
                Raster::Rgba16(img.to_rgba16())
            } else {
                Raster::Rgb16(img.to_rgb16())
            }
        }
        other => {
            if has_alpha {
                Raster::Rgba8(other.to_rgba8())
            } else {
                Raster::Rgb8(other.to_rgb8())
            }
        }
    };
    if let Raster::Rgb32F(i) = &raster {
        check_floats(path, i.as_raw())?;
    }
    if let Raster::Rgba32F(i) = &raster {
        check_floats(path, i.as_raw())?;
    }
    Ok(raster)
}

fn check_floats(path: &Path, data: &[f32]) -> Result<()> {
    let bad = data.iter().filter(|v| !v.is_finite()).count();
    if bad > 0 {
        return Err(Error::BadPixels {
            path: path.to_owned(),
            reason: format!("{bad} NaN or infinite values"),
        });
    }
    let neg = data.iter().filter(|&&v| v < 0.0).count();
    if neg > 0 {
        return Err(Error::BadPixels {
            path: path.to_owned(),
            reason: format!("{neg} negative values"),
        });
    }
    Ok(())
}

/// Decodes a mask into \[0,1\].
///
/// Rule: if the file has an alpha channel that varies (it carries the shape),
/// the alpha is the mask; otherwise the luminance of the colour channels is.
/// L, LA, RGB, RGBA, 8/16-bit and float files are accepted.
pub fn load_mask(path: &Path, limits: Limits) -> Result<Plane> {
    mask_from(decode_image(path, limits)?, path)
}

/// [`load_mask`] for a mask held in memory (`name` for messages).
pub fn mask_from_bytes(bytes: &[u8], name: &Path, limits: Limits) -> Result<Plane> {
    mask_from(decode_bytes(bytes, name, limits)?, name)
}

fn mask_from(img: DynamicImage, path: &Path) -> Result<Plane> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    if let DynamicImage::ImageRgb32F(_) | DynamicImage::ImageRgba32F(_) = img {
        check_floats(path, img.to_rgba32f().as_raw())?;
    }
    let rgba = img.to_rgba32f();
    let alpha_varies = img.color().has_alpha() && {
        let first = rgba.as_raw()[3];
        rgba.pixels().any(|p| (p.0[3] - first).abs() > 1e-6)
    };
    let data: Vec<f32> = if alpha_varies {
        rgba.pixels().map(|p| p.0[3].clamp(0.0, 1.0)).collect()
    } else {
        // Grey pixels keep their exact value (the weighted sum of three equal
        // values can round below it, so a white RGB mask would not be exactly 1).
        rgba.pixels()
            .map(|p| {
                let [r, g, b, _] = p.0;
                let v = if r == g && g == b {
                    r
                } else {
                    0.2126 * r + 0.7152 * g + 0.0722 * b
                };
                v.clamp(0.0, 1.0)
            })
            .collect()
    };
    Plane::from_vec(w, h, data).ok_or_else(|| Error::Decode {
        path: path.to_owned(),
        reason: "mask size".into(),
    })
}

/// Checks a mask against the image it cuts out: same size, not empty, not full.
///
/// "Empty" means no pixel above 1/255; "full" means no pixel below 1 - 1/255.
pub fn check_mask(mask: &Plane, width: usize, height: usize, path: &Path) -> Result<()> {
    if (mask.width, mask.height) != (width, height) {
        return Err(Error::MaskSize {
            path: path.to_owned(),
            mask_w: mask.width,
            mask_h: mask.height,
            image_w: width,
            image_h: height,
        });
    }
    let t = 1.0 / 255.0;
    if !mask.data.iter().any(|&a| a > t) {
        return Err(Error::EmptyMask {
            path: path.to_owned(),
        });
    }
    if !mask.data.iter().any(|&a| a < 1.0 - t) {
        return Err(Error::FullMask {
            path: path.to_owned(),
        });
    }
    Ok(())
}

/// The file in `dir` whose stem is `stem` and whose extension is an image format, if any.
#[must_use]
pub fn find_image(dir: &Path, stem: &str) -> Option<PathBuf> {
    const EXTS: [&str; 8] = ["png", "jpg", "jpeg", "tif", "tiff", "webp", "exr", "PNG"];
    EXTS.iter()
        .map(|e| dir.join(format!("{stem}.{e}")))
        .find(|p| p.is_file())
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::ImageBuffer;

    #[test]
    fn mask_rule_alpha_or_luminance() {
        let dir = tempfile::tempdir().unwrap();
        // RGBA whose alpha carries the shape.
        let mut im = image::RgbaImage::new(4, 2);
        im.put_pixel(1, 1, image::Rgba([0, 0, 0, 255]));
        let p = dir.path().join("a.png");
        im.save(&p).unwrap();
        let m = load_mask(&p, Limits::default()).unwrap();
        assert_eq!(m.get(1, 1), 1.0);
        assert_eq!(m.get(0, 0), 0.0);
        // RGBA with constant alpha: the luminance is the mask.
        let mut im = image::RgbaImage::from_pixel(4, 2, image::Rgba([0, 0, 0, 255]));
        im.put_pixel(2, 0, image::Rgba([255, 255, 255, 255]));
        im.save(&p).unwrap();
        let m = load_mask(&p, Limits::default()).unwrap();
        assert!((m.get(2, 0) - 1.0).abs() < 1e-6);
        assert_eq!(m.get(1, 1), 0.0);
        // 16-bit grey.
        let im = ImageBuffer::<image::Luma<u16>, _>::from_pixel(3, 3, image::Luma([32768u16]));
        let p16 = dir.path().join("b.png");
        im.save(&p16).unwrap();
        let m = load_mask(&p16, Limits::default()).unwrap();
        assert!((m.get(0, 0) - 0.5).abs() < 1e-3);
    }

    #[test]
    fn check_mask_cases() {
        let p = Path::new("m.png");
        let mut m = Plane::filled(3, 3, 0.0);
        assert!(matches!(
            check_mask(&m, 3, 3, p),
            Err(Error::EmptyMask { .. })
        ));
        m.set(0, 0, 1.0);
        assert!(check_mask(&m, 3, 3, p).is_ok());
        assert!(matches!(
            check_mask(&m, 4, 3, p),
            Err(Error::MaskSize { .. })
        ));
        let full = Plane::filled(3, 3, 1.0);
        assert!(matches!(
            check_mask(&full, 3, 3, p),
            Err(Error::FullMask { .. })
        ));
    }
}
