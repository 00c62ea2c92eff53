//! Resizing planes and RGB images (fast_image_resize, triangle filter with
//! antialiasing support when downscaling) and the working-size rule.

use fast_image_resize::images::{Image as FirImage, ImageRef};
use fast_image_resize::{FilterType, PixelType, ResizeAlg, ResizeOptions, Resizer};

use glam::Vec3;
use rayon::prelude::*;

use crate::buffer::{Image, Normals, Plane, Rgb};

/// The size `(w, h)` scaled so its long side is at most `max_side` (never upscaled), at least 1x1.
#[must_use]
pub fn fit_within(width: usize, height: usize, max_side: usize) -> (usize, usize) {
    let long = width.max(height);
    if long <= max_side || long == 0 {
        return (width.max(1), height.max(1));
    }
    let s = max_side as f64 / long as f64;
    (
        ((width as f64 * s).round() as usize).max(1),
        ((height as f64 * s).round() as usize).max(1),
    )
}

/// Resizes `src` (`sw x sh` pixels of `pt`) into `dst` (`dw x dh`), in
/// place: the typed images below hand their own buffers over, so the
/// result is not copied again (at 1 MP, six resizes of the editor's quick
/// pass were a third allocation and copying). A size mismatch leaves `dst`
/// untouched rather than panic.
fn resize_into(
    src: &[u8],
    sw: usize,
    sh: usize,
    dst: &mut [u8],
    dw: usize,
    dh: usize,
    pt: PixelType,
) {
    let options = ResizeOptions::new().resize_alg(ResizeAlg::Convolution(FilterType::Bilinear));
    let (Ok(src), Ok(mut dst)) = (
        ImageRef::new(sw as u32, sh as u32, src, pt),
        FirImage::from_slice_u8(dw as u32, dh as u32, dst, pt),
    ) else {
        return;
    };
    let _ = Resizer::new().resize(&src, &mut dst, &options);
}

/// RGBA8 pixels (row-major, `sw x sh`) resized to `dw x dh`, for display
/// images that are upsampled after encoding (4 bytes a pixel instead of 12).
#[must_use]
pub fn resize_rgba8(src: &[[u8; 4]], sw: usize, sh: usize, dw: usize, dh: usize) -> Vec<[u8; 4]> {
    if (sw, sh) == (dw, dh) || src.len() != sw * sh {
        return src.to_vec();
    }
    let mut dst = vec![[0u8; 4]; dw * dh];
    resize_into(
        bytemuck::cast_slice(src),
        sw,
        sh,
        bytemuck::cast_slice_mut(&mut dst),
        dw,
        dh,
        PixelType::U8x4,
    );
    dst
}

/// `plane` resized to `width x height`.
#[must_use]
pub fn resize_plane(plane: &Plane, width: usize, height: usize) -> Plane {
    if (plane.width, plane.height) == (width, height) {
        return plane.clone();
    }
    let mut data = vec![0.0f32; width * height];
    resize_into(
        bytemuck::cast_slice(&plane.data),
        plane.width,
        plane.height,
        bytemuck::cast_slice_mut(&mut data),
        width,
        height,
        PixelType::F32,
    );
    Image {
        width,
        height,
        data,
    }
}

/// `rgb` resized to `width x height`.
#[must_use]
pub fn resize_rgb(rgb: &Rgb, width: usize, height: usize) -> Rgb {
    if (rgb.width, rgb.height) == (width, height) {
        return rgb.clone();
    }
    let mut data = vec![[0.0f32; 3]; width * height];
    resize_into(
        bytemuck::cast_slice(&rgb.data),
        rgb.width,
        rgb.height,
        bytemuck::cast_slice_mut(&mut data),
        width,
        height,
        PixelType::F32x3,
    );
    Image {
        width,
        height,
        data,
    }
}

/// Normals resized to `width x height` and renormalised (`+z` where a value
/// degenerates, e.g. between opposite normals).
#[must_use]
pub fn resize_normals(n: &Normals, width: usize, height: usize) -> Normals {
    if (n.width, n.height) == (width, height) {
        return n.clone();
    }
    let rgb = n.map(|v| [v.x, v.y, v.z]);
    let data = resize_rgb(&rgb, width, height)
        .data
        .par_iter()
        .map(|&p| Vec3::from_array(p).normalize_or(Vec3::Z))
        .collect();
    Image {
        width,
        height,
        data,
    }
}

/// Bilinear sample of `plane` at continuous pixel-centre coordinates `(x, y)`
/// (pixel `i` has its centre at `i`), clamped at the borders.
#[inline]
#[must_use]
pub fn sample_bilinear(plane: &Plane, x: f32, y: f32) -> f32 {
    let x = x.clamp(0.0, (plane.width - 1) as f32);
    let y = y.clamp(0.0, (plane.height - 1) as f32);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = (
        (x0 + 1).min(plane.width - 1),
        (y0 + 1).min(plane.height - 1),
    );
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let top = plane.get(x0, y0) * (1.0 - fx) + plane.get(x1, y0) * fx;
    let bot = plane.get(x0, y1) * (1.0 - fx) + plane.get(x1, y1) * fx;
    top * (1.0 - fy) + bot * fy
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_rule() {
        assert_eq!(fit_within(2000, 1000, 1024), (1024, 512));
        assert_eq!(fit_within(300, 200, 1024), (300, 200));
        assert_eq!(fit_within(5000, 1, 100), (100, 1));
    }

    #[test]
    fn constant_stays_constant() {
        let p = Plane::filled(40, 30, 0.25);
        let r = resize_plane(&p, 13, 7);
        assert_eq!((r.width, r.height), (13, 7));
        assert!(r.data.iter().all(|&v| (v - 0.25).abs() < 1e-5));
        let c = Rgb::filled(10, 10, [0.1, 0.2, 0.3]);
        let u = resize_rgb(&c, 25, 17);
        assert!(u.data.iter().all(|p| (p[2] - 0.3).abs() < 1e-5));
        let px = vec![[10u8, 200, 30, 255]; 8 * 6];
        let up = resize_rgba8(&px, 8, 6, 21, 15);
        assert_eq!(up.len(), 21 * 15);
        assert!(up.iter().all(|&p| p == [10, 200, 30, 255]));
        // A buffer of the wrong length comes back unchanged, never a panic.
        assert_eq!(resize_rgba8(&px[1..], 8, 6, 4, 3).len(), px.len() - 1);
    }

    #[test]
    fn bilinear_midpoint() {
        let p = Plane::from_vec(2, 1, vec![0.0, 1.0]).unwrap();
        assert!((sample_bilinear(&p, 0.5, 0.0) - 0.5).abs() < 1e-6);
        assert_eq!(sample_bilinear(&p, -3.0, 9.0), 0.0);
    }
}
