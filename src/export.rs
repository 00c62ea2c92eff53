//! Writing results: atomic file writes (temporary file in the destination
//! folder, then rename, so a failure never leaves a partial file), image
//! encoders for composites and layers, and JSON.

use std::io::{BufWriter, Write};
use std::path::Path;

use image::{DynamicImage, ImageBuffer, ImageFormat};

use crate::buffer::{Normals, Plane, Rgb};
use crate::color::{encode_u16, Transfer};
use crate::error::{Error, Result};
use crate::raster::Raster;

fn write_error(path: &Path, reason: impl std::fmt::Display) -> Error {
    Error::Write {
        path: path.to_owned(),
        reason: reason.to_string(),
    }
}

/// Writes a file atomically: `write` fills a temporary file next to `path`,
/// which is renamed over `path` only when it succeeded.
pub fn atomic_write(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<&mut std::fs::File>) -> Result<()>,
) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(write_error(path, "folder does not exist"));
    }
    let mut tmp = tempfile::Builder::new()
        .prefix(".relight-")
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(|e| write_error(path, e))?;
    {
        let mut w = BufWriter::new(tmp.as_file_mut());
        write(&mut w)?;
        w.flush().map_err(|e| write_error(path, e))?;
    }
    // Temporary files are created owner-only (0600); an export is an ordinary
    // file, so it gets the usual rw-r--r-- before it takes its final name.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))
            .map_err(|e| write_error(path, e))?;
    }
    tmp.persist(path).map_err(|e| write_error(path, e.error))?;
    Ok(())
}

/// The image format for `path`'s extension; an error names the path when it has none we write.
pub fn output_format(path: &Path) -> Result<ImageFormat> {
    let fmt = ImageFormat::from_path(path).map_err(|_| {
        write_error(
            path,
            "unknown output format (use .png, .tif, .jpg, .webp or .exr)",
        )
    })?;
    match fmt {
        ImageFormat::Png
        | ImageFormat::Tiff
        | ImageFormat::Jpeg
        | ImageFormat::WebP
        | ImageFormat::OpenExr => Ok(fmt),
        _ => Err(write_error(
            path,
            "unsupported output format (use .png, .tif, .jpg, .webp or .exr)",
        )),
    }
}

/// Encodes `img` as `format` into `path` atomically.
pub fn save_dynamic(img: &DynamicImage, path: &Path, format: ImageFormat) -> Result<()> {
    atomic_write(path, |w| {
        // Encoders need Seek; encode to memory first, then stream out.
        let mut buf = std::io::Cursor::new(Vec::new());
        img.write_to(&mut buf, format)
            .map_err(|e| write_error(path, e))?;
        w.write_all(buf.get_ref()).map_err(|e| write_error(path, e))
    })
}

/// Saves a composite. PNG and TIFF keep the stored bit depth (8 or 16; float
/// input is written as 16-bit encoded with `transfer`); JPEG and WebP are 8-bit;
/// EXR is linear float.
pub fn save_raster(raster: &Raster, path: &Path, transfer: Transfer) -> Result<()> {
    let format = output_format(path)?;
    let img = match (format, raster.is_float()) {
        (ImageFormat::OpenExr, true) => raster.to_dynamic(),
        (ImageFormat::OpenExr, false) => {
            let lin = raster.to_linear(transfer);
            let raw: Vec<f32> = lin.data.iter().flat_map(|p| *p).collect();
            DynamicImage::ImageRgb32F(
                ImageBuffer::from_raw(lin.width as u32, lin.height as u32, raw)
                    .ok_or_else(|| write_error(path, "size"))?,
            )
        }
        (_, true) => {
            let lin = raster.to_linear(transfer);
            rgb16_image(&lin, transfer, path)?
        }
        (ImageFormat::Jpeg | ImageFormat::WebP, false) => {
            DynamicImage::ImageRgb8(raster.to_dynamic().to_rgb8())
        }
        _ => raster.to_dynamic(),
    };
    save_dynamic(&img, path, format)
}

fn rgb16_image(rgb: &Rgb, transfer: Transfer, path: &Path) -> Result<DynamicImage> {
    let raw: Vec<u16> = rgb
        .data
        .iter()
        .flat_map(|p| p.map(|v| encode_u16(transfer, v)))
        .collect();
    ImageBuffer::from_raw(rgb.width as u32, rgb.height as u32, raw)
        .map(DynamicImage::ImageRgb16)
        .ok_or_else(|| write_error(path, "buffer size"))
}

/// Linear RGB as a 16-bit PNG, sRGB-encoded (values clamped to \[0,1\]).
pub fn save_rgb16(rgb: &Rgb, path: &Path) -> Result<()> {
    save_dynamic(
        &rgb16_image(rgb, Transfer::Srgb, path)?,
        path,
        ImageFormat::Png,
    )
}

/// A plane as a 16-bit grey PNG: sRGB-encoded when `srgb` (shading previews),
/// else stored linearly (depth, mask). Values clamped to \[0,1\].
pub fn save_gray16(plane: &Plane, path: &Path, srgb: bool) -> Result<()> {
    let raw: Vec<u16> = plane
        .data
        .iter()
        .map(|&v| {
            if srgb {
                encode_u16(Transfer::Srgb, v)
            } else {
                (v.clamp(0.0, 1.0) * 65535.0 + 0.5) as u16
            }
        })
        .collect();
    let img =
        ImageBuffer::<image::Luma<u16>, _>::from_raw(plane.width as u32, plane.height as u32, raw)
            .ok_or_else(|| write_error(path, "buffer size"))?;
    save_dynamic(&DynamicImage::ImageLuma16(img), path, ImageFormat::Png)
}

/// Normals as a 16-bit PNG storing `(n + 1) / 2` linearly (DESIGN §1).
pub fn save_normals16(normals: &Normals, path: &Path) -> Result<()> {
    let raw: Vec<u16> = normals
        .data
        .iter()
        .flat_map(|n| {
            [n.x, n.y, n.z].map(|v| (((v + 1.0) * 0.5).clamp(0.0, 1.0) * 65535.0 + 0.5) as u16)
        })
        .collect();
    let img = ImageBuffer::<image::Rgb<u16>, _>::from_raw(
        normals.width as u32,
        normals.height as u32,
        raw,
    )
    .ok_or_else(|| write_error(path, "buffer size"))?;
    save_dynamic(&DynamicImage::ImageRgb16(img), path, ImageFormat::Png)
}

/// Linear RGB as float EXR.
pub fn save_exr_rgb(rgb: &Rgb, path: &Path) -> Result<()> {
    let raw: Vec<f32> = rgb.data.iter().flat_map(|p| *p).collect();
    let img = ImageBuffer::<image::Rgb<f32>, _>::from_raw(rgb.width as u32, rgb.height as u32, raw)
        .ok_or_else(|| write_error(path, "buffer size"))?;
    save_dynamic(&DynamicImage::ImageRgb32F(img), path, ImageFormat::OpenExr)
}

/// A plane as float EXR (written as grey RGB, which every EXR reader opens).
pub fn save_exr_gray(plane: &Plane, path: &Path) -> Result<()> {
    save_exr_rgb(&plane.map(|v| [v, v, v]), path)
}

/// Writes planar `f32` data as a NumPy `.npy` file (format 1.0, little-endian
/// `<f4`, C order) of the given `shape`, atomically.
pub fn save_npy(data: &[f32], shape: &[usize], path: &Path) -> Result<()> {
    if shape.iter().product::<usize>() != data.len() {
        return Err(write_error(path, "array shape does not match its data"));
    }
    let dims: Vec<String> = shape.iter().map(ToString::to_string).collect();
    let tuple = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {tuple}, }}");
    // Magic (6) + version (2) + length (2) + header + '\n', padded to 64 bytes.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let len = u16::try_from(header.len()).map_err(|_| write_error(path, "npy header too long"))?;
    atomic_write(path, |w| {
        let mut bytes = Vec::with_capacity(10 + header.len() + 4 * data.len());
        bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
        bytes.extend_from_slice(&len.to_le_bytes());
        bytes.extend_from_slice(header.as_bytes());
        for v in data {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        w.write_all(&bytes).map_err(|e| write_error(path, e))
    })
}

/// Serialises `value` as pretty JSON to `path` atomically.
pub fn save_json<T: serde::Serialize>(value: &T, path: &Path) -> Result<()> {
    atomic_write(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(|e| write_error(path, e))?;
        w.write_all(b"\n").map_err(|e| write_error(path, e))
    })
}

/// Refuses an output path that names one of the inputs (DESIGN §7).
pub fn check_not_input(out: &Path, inputs: &[&Path]) -> Result<()> {
    let canon = |p: &Path| std::fs::canonicalize(p).ok();
    if let Some(o) = canon(out) {
        if inputs
            .iter()
            .any(|i| canon(i).as_deref() == Some(o.as_path()))
        {
            return Err(Error::OverwriteInput {
                path: out.to_owned(),
            });
        }
    }
    Ok(())
}

/// Output formats of a composite export (the editor's export window).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormat {
    Png8,
    Png16,
    Exr,
}

impl ExportFormat {
    /// Label for a format menu.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            ExportFormat::Png8 => "PNG 8-bit",
            ExportFormat::Png16 => "PNG 16-bit",
            ExportFormat::Exr => "EXR (linear float)",
        }
    }

    /// File extension.
    #[must_use]
    pub fn extension(self) -> &'static str {
        match self {
            ExportFormat::Png8 | ExportFormat::Png16 => "png",
            ExportFormat::Exr => "exr",
        }
    }
}

/// Writes a composite as 8/16-bit PNG or linear EXR (atomically): 8 and 16
/// bits re-quantize the composite (a float one through `transfer`), EXR
/// keeps what it holds.
pub fn write_composite(
    out: &Raster,
    path: &Path,
    format: ExportFormat,
    transfer: Transfer,
) -> Result<()> {
    let raster = match format {
        ExportFormat::Png8 => {
            if out.is_float() {
                Raster::from_linear_u8(&out.to_linear(transfer), transfer)
            } else {
                Raster::Rgb8(out.to_dynamic().to_rgb8())
            }
        }
        ExportFormat::Png16 => {
            if out.is_float() {
                out.clone()
            } else {
                Raster::Rgb16(out.to_dynamic().to_rgb16())
            }
        }
        ExportFormat::Exr => out.clone(),
    };
    save_raster(&raster, path, transfer)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_is_aligned_and_data_follows() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        save_npy(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &[1, 2, 3], &p).unwrap();
        let b = std::fs::read(&p).unwrap();
        assert_eq!(&b[..8], b"\x93NUMPY\x01\x00");
        let hlen = usize::from(u16::from_le_bytes([b[8], b[9]]));
        assert_eq!((10 + hlen) % 64, 0);
        let header = std::str::from_utf8(&b[10..10 + hlen]).unwrap();
        assert!(header.contains("'shape': (1, 2, 3)"), "{header}");
        assert_eq!(b.len(), 10 + hlen + 24);
        assert_eq!(&b[10 + hlen..10 + hlen + 4], &1.0f32.to_le_bytes());
        assert!(save_npy(&[1.0], &[2], &p).is_err());
    }

    #[cfg(unix)]
    #[test]
    fn written_files_are_world_readable() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.json");
        save_json(&1, &p).unwrap();
        let mode = std::fs::metadata(&p).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o644);
    }

    #[test]
    fn failed_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.png");
        let r = atomic_write(&p, |_| Err(Error::Invalid("boom".into())));
        assert!(r.is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        assert!(save_rgb16(
            &Rgb::filled(2, 2, [0.5; 3]),
            &dir.path().join("missing/x.png")
        )
        .is_err());
    }

    #[test]
    fn refuses_to_overwrite_input() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("in.png");
        std::fs::write(&p, b"x").unwrap();
        assert!(check_not_input(&p, &[&p]).is_err());
        assert!(check_not_input(&dir.path().join("out.png"), &[&p]).is_ok());
    }

    #[test]
    fn layers_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.exr");
        save_exr_gray(&Plane::filled(3, 2, 2.5), &p).unwrap();
        let back = image::open(&p).unwrap().to_rgb32f();
        assert_eq!(back.get_pixel(1, 1).0[0], 2.5);
    }
}
