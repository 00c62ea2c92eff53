//! The image panes: which layers exist, their display encodings, the
//! four-pane grid with one pane maximisable, and the zoom and pan every pane
//! shares.

use eframe::egui::{self, Color32, ColorImage, Pos2, Rect as ERect, Vec2};
use rayon::prelude::*;

use crate::buffer::{Normals, Plane, Rect, Rgb};

use super::render::SrgbLut;

/// A layer a pane can show. The digit keys pick one (see [`Layer::key`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Layer {
    /// The relit composite.
    Composite,
    /// Composite albedo `A^c` before the edit.
    Albedo,
    /// The composite shading shown (refined, or Lambertian while the network runs).
    Shading,
    /// Camera-space normals as `(n + 1) / 2`.
    Normals,
    /// The object's relative depth (larger = closer = brighter).
    Depth,
    /// The object mask.
    Mask,
    /// The naive paste, before harmonization.
    Original,
    /// Lambertian composite shading `S~c`.
    Lambertian,
    /// The re-shading stage's output.
    Refined,
    /// Harmonized composite albedo `A^h`.
    HarmonizedAlbedo,
    /// What the object's shadow multiplies the background's shading by (white: untouched).
    Shadow,
}

impl Layer {
    /// Every layer, in key order (1..9, then 0, then H for the shadow).
    pub const ALL: [Layer; 11] = [
        Layer::Composite,
        Layer::Albedo,
        Layer::Shading,
        Layer::Normals,
        Layer::Depth,
        Layer::Mask,
        Layer::Original,
        Layer::Lambertian,
        Layer::Refined,
        Layer::HarmonizedAlbedo,
        Layer::Shadow,
    ];

    /// The panes of the 2x2 grid, in reading order.
    pub const GRID: [Layer; 4] = [
        Layer::Albedo,
        Layer::Shading,
        Layer::Normals,
        Layer::Composite,
    ];

    /// Name shown on the pane.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Layer::Composite => "Composite",
            Layer::Albedo => "Albedo",
            Layer::Shading => "Shading",
            Layer::Normals => "Normals",
            Layer::Depth => "Depth",
            Layer::Mask => "Mask",
            Layer::Original => "Original",
            Layer::Lambertian => "Lambertian shading",
            Layer::Refined => "Refined shading",
            Layer::HarmonizedAlbedo => "Harmonized albedo",
            Layer::Shadow => "Shadow",
        }
    }

    /// The key that maximises it (a digit; H for the shadow).
    #[must_use]
    pub fn key(self) -> egui::Key {
        use egui::Key;
        const KEYS: [Key; 11] = [
            Key::Num1,
            Key::Num2,
            Key::Num3,
            Key::Num4,
            Key::Num5,
            Key::Num6,
            Key::Num7,
            Key::Num8,
            Key::Num9,
            Key::Num0,
            Key::H,
        ];
        let i = Layer::ALL.iter().position(|&l| l == self).unwrap_or(0);
        KEYS[i]
    }

    /// Texture name.
    #[must_use]
    pub fn texture_name(self) -> String {
        format!("relight-layer-{self:?}")
    }
}

/// Zoom and pan shared by every pane: `zoom` is relative to "fit" (1 = the
/// whole image fits the pane), `center` the image point at the pane's centre
/// in normalised image coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub zoom: f32,
    pub center: Vec2,
}

impl Default for View {
    fn default() -> Self {
        Self {
            zoom: 1.0,
            center: Vec2::splat(0.5),
        }
    }
}

/// Smallest and largest zoom relative to fit.
pub const ZOOM_RANGE: (f32, f32) = (0.1, 64.0);

/// How an image of `size` pixels is drawn into a pane rectangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement2d {
    pub pane: ERect,
    /// Points per image pixel.
    pub scale: f32,
    /// Screen position of image pixel (0, 0).
    pub origin: Pos2,
    pub size: Vec2,
}

impl Placement2d {
    /// Screen position of an image point (pixels).
    #[must_use]
    pub fn to_screen(&self, p: Vec2) -> Pos2 {
        self.origin + p * self.scale
    }

    /// Image point (pixels) under a screen position.
    #[must_use]
    pub fn to_image(&self, p: Pos2) -> Vec2 {
        (p - self.origin) / self.scale
    }

    /// The image's rectangle on screen.
    #[must_use]
    pub fn image_rect(&self) -> ERect {
        ERect::from_min_size(self.origin, self.size * self.scale)
    }
}

/// The four grid panes' rectangles in `area`, in [`Layer::GRID`] order.
///
/// The grid is 2x2 unless one row or one column of four panes shows the
/// image at least 5% larger: a portrait photo in a landscape window gets four
/// side-by-side panes instead of four half-empty ones.
#[must_use]
pub fn grid_rects(area: ERect, image: Vec2) -> [ERect; 4] {
    let (iw, ih) = (image.x.max(1.0), image.y.max(1.0));
    let scale = |cols: f32, rows: f32| (area.width() / cols / iw).min(area.height() / rows / ih);
    // Ties keep the 2x2 grid (the paper's interface).
    let layouts = [(2usize, 2usize), (4, 1), (1, 4)];
    let mut best = layouts[0];
    for l in layouts {
        if scale(l.0 as f32, l.1 as f32) > 1.05 * scale(best.0 as f32, best.1 as f32) {
            best = l;
        }
    }
    let (cols, rows) = best;
    let (w, h) = (area.width() / cols as f32, area.height() / rows as f32);
    std::array::from_fn(|i| {
        let (c, r) = (i % cols, i / cols);
        ERect::from_min_size(
            Pos2::new(area.min.x + c as f32 * w, area.min.y + r as f32 * h),
            Vec2::new(w, h),
        )
    })
}

impl View {
    /// Where an image of `size` pixels goes in `pane`.
    #[must_use]
    pub fn place(&self, pane: ERect, size: Vec2) -> Placement2d {
        let fit = (pane.width() / size.x.max(1.0)).min(pane.height() / size.y.max(1.0));
        let scale = (fit * self.zoom).max(1e-6);
        let origin = pane.center() - self.center * size * scale;
        Placement2d {
            pane,
            scale,
            origin,
            size,
        }
    }

    /// Zooms by `factor` keeping the image point under `anchor` where it is.
    pub fn zoom_at(&mut self, factor: f32, anchor: Pos2, at: &Placement2d) {
        let before = at.to_image(anchor);
        self.zoom = (self.zoom * factor).clamp(ZOOM_RANGE.0, ZOOM_RANGE.1);
        let new = self.place(at.pane, at.size);
        // Move the centre so `before` stays under the anchor.
        let after = new.to_image(anchor);
        self.center += (before - after) / at.size.max(Vec2::splat(1.0));
    }

    /// Pans by a screen-space delta.
    pub fn pan(&mut self, delta: Vec2, at: &Placement2d) {
        self.center -= delta / at.scale / at.size.max(Vec2::splat(1.0));
        self.center = self.center.clamp(Vec2::splat(-0.5), Vec2::splat(1.5));
    }

    /// The zoom at which one image pixel is one screen pixel in `at`'s pane.
    #[must_use]
    pub fn one_to_one(&self, at: &Placement2d, pixels_per_point: f32) -> f32 {
        let fit = at.scale / self.zoom;
        (1.0 / (pixels_per_point * fit)).clamp(ZOOM_RANGE.0, ZOOM_RANGE.1)
    }
}

/// Linear RGB to a display image.
#[must_use]
pub fn rgb_image(rgb: &Rgb, lut: &SrgbLut) -> ColorImage {
    let px: Vec<Color32> = rgb
        .data
        .par_iter()
        .map(|p| Color32::from_rgb(lut.encode(p[0]), lut.encode(p[1]), lut.encode(p[2])))
        .collect();
    ColorImage::new([rgb.width, rgb.height], px)
}

/// A plane to a grey display image: sRGB-encoded `v * gain` when `srgb`
/// (shading), else `v` stored linearly (mask, depth).
#[must_use]
pub fn grey_image(plane: &Plane, gain: f32, srgb: bool, lut: &SrgbLut) -> ColorImage {
    let px: Vec<Color32> = plane
        .data
        .par_iter()
        .map(|&v| {
            let g = if srgb {
                lut.encode(v * gain)
            } else {
                (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
            };
            Color32::from_gray(g)
        })
        .collect();
    ColorImage::new([plane.width, plane.height], px)
}

/// Normals as `(n + 1) / 2` in RGB (stored as is, like the layer files).
#[must_use]
pub fn normals_image(n: &Normals) -> ColorImage {
    let px: Vec<Color32> = n
        .data
        .par_iter()
        .map(|v| {
            let c = |x: f32| (((x + 1.0) * 0.5).clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
            Color32::from_rgb(c(v.x), c(v.y), c(v.z))
        })
        .collect();
    ColorImage::new([n.width, n.height], px)
}

/// An (opaque) display image resized to `w x h` in its 8-bit encoding:
/// the background's layers are encoded at their analysis size and then
/// resized to the display size, ten times fewer pixels to encode.
#[must_use]
pub fn resize_image(img: &ColorImage, w: usize, h: usize) -> ColorImage {
    let [sw, sh] = img.size;
    let src: Vec<[u8; 4]> = img.pixels.iter().map(|c| c.to_array()).collect();
    let px = crate::resample::resize_rgba8(&src, sw, sh, w, h)
        .into_iter()
        .map(|[r, g, b, a]| Color32::from_rgba_premultiplied(r, g, b, a))
        .collect();
    ColorImage::new([w, h], px)
}

/// Writes a `rect`-sized block of pixels into `image` at `rect`.
pub fn paste_block(image: &mut ColorImage, rect: Rect, block: &ColorImage) {
    let w = image.width();
    for y in 0..rect.height.min(block.height()) {
        let dst = (rect.y + y) * w + rect.x;
        let src = y * block.width();
        let n = rect.width.min(block.width()).min(w.saturating_sub(rect.x));
        if dst + n <= image.pixels.len() {
            image.pixels[dst..dst + n].copy_from_slice(&block.pixels[src..src + n]);
        }
    }
}

/// RGBA8 rows to a colour image.
#[must_use]
pub fn block_image(width: usize, height: usize, px: &[[u8; 4]]) -> ColorImage {
    ColorImage::new(
        [width, height],
        px.par_iter()
            .map(|p| Color32::from_rgb(p[0], p[1], p[2]))
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn view_maps_and_zooms_about_the_anchor() {
        let pane = ERect::from_min_size(Pos2::new(10.0, 20.0), Vec2::new(200.0, 100.0));
        let size = Vec2::new(400.0, 100.0);
        let mut v = View::default();
        let at = v.place(pane, size);
        assert!((at.scale - 0.5).abs() < 1e-6);
        assert!((at.to_screen(Vec2::ZERO) - Pos2::new(10.0, 45.0)).length() < 1e-4);
        let anchor = Pos2::new(60.0, 70.0);
        let before = at.to_image(anchor);
        v.zoom_at(2.0, anchor, &at);
        let at2 = v.place(pane, size);
        assert!((at2.to_image(anchor) - before).length() < 1e-3);
        assert!((v.one_to_one(&at2, 1.0) - 2.0).abs() < 1e-5);
    }

    #[test]
    fn grid_is_2x2_for_landscape_and_one_row_for_portrait() {
        let area = ERect::from_min_size(Pos2::new(0.0, 10.0), Vec2::new(1200.0, 700.0));
        let g = grid_rects(area, Vec2::new(1224.0, 816.0));
        assert_eq!(g[1].min, Pos2::new(600.0, 10.0));
        assert_eq!(g[2].min, Pos2::new(0.0, 360.0));
        let g = grid_rects(area, Vec2::new(600.0, 900.0));
        assert_eq!(
            g[3],
            ERect::from_min_size(Pos2::new(900.0, 10.0), Vec2::new(300.0, 700.0))
        );
        // A very wide image in a tall window: one column.
        let tall = ERect::from_min_size(Pos2::ZERO, Vec2::new(500.0, 1400.0));
        assert_eq!(
            grid_rects(tall, Vec2::new(2000.0, 500.0))[1].min,
            Pos2::new(0.0, 350.0)
        );
    }

    #[test]
    fn every_layer_has_its_own_key() {
        let mut keys: Vec<_> = Layer::ALL.iter().map(|l| l.key()).collect();
        keys.dedup();
        assert_eq!(keys.len(), Layer::ALL.len());
    }
}
