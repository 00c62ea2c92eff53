//! The light-sphere widget: a sphere shaded with the current light (its
//! colours included); dragging on it points the light at the dragged spot
//! (x right, y up, z toward the viewer, as the camera space). A ring marks
//! the estimated light, a dot the current one.
//!
//! The disc is the hemisphere the light is in: in front of the object
//! (`l_z >= 0`, where the fit keeps its estimate, DESIGN §1) or, after the
//! "Behind the object" switch ([`LightEdit::switched_side`]), behind it
//! (`l_z < 0`: a back light rims the object and its shadow falls toward
//! the camera, as in a photo against the sun). A drag keeps the light's
//! side; the dot is hollow while the light is behind. Dragging outside the
//! disc gives a grazing light (`l_z = 0`) in that direction, still on the
//! light's side.

use eframe::egui::{self, Color32, ColorImage, Pos2, Sense, Stroke, TextureOptions, Vec2};
use glam::Vec3;

use super::edit::LightEdit;
use super::render::SrgbLut;

/// Accessible name of the widget (tests find it by this).
pub const LABEL: &str = "Light direction";

/// Pixel size of the shaded sphere image.
const RES: usize = 96;

/// The unit direction for a point in the widget, `p` in [-1,1]^2 with y up,
/// in the front hemisphere or, `behind`, the back one.
#[must_use]
pub fn direction_at(p: Vec2, behind: bool) -> Vec3 {
    let r2 = p.x * p.x + p.y * p.y;
    if r2 >= 1.0 {
        // Grazing, on the chosen side (-0.0 behind: `LightEdit::is_behind`).
        let r = r2.sqrt();
        Vec3::new(p.x / r, p.y / r, if behind { -0.0 } else { 0.0 })
    } else {
        let z = (1.0 - r2).sqrt();
        Vec3::new(p.x, p.y, if behind { -z } else { z })
    }
}

/// The sphere shaded with `light`: `colour max(n . l, 0) + ambient_colour c`
/// scaled by `gain`, sRGB-encoded; transparent outside the disc.
#[must_use]
pub fn sphere_image(light: &LightEdit, gain: f32, lut: &SrgbLut) -> ColorImage {
    let l = light.light();
    let mut px = vec![Color32::TRANSPARENT; RES * RES];
    for y in 0..RES {
        for x in 0..RES {
            let u = (x as f32 + 0.5) / RES as f32 * 2.0 - 1.0;
            let v = 1.0 - (y as f32 + 0.5) / RES as f32 * 2.0;
            let r2 = u * u + v * v;
            if r2 > 1.0 {
                continue;
            }
            let n = Vec3::new(u, v, (1.0 - r2).sqrt());
            let d = n.dot(l.direction).max(0.0);
            let s = [0, 1, 2]
                .map(|k| (light.color[k] * d + light.ambient_color[k] * l.ambient) * 0.6 * gain);
            // Antialiased rim.
            let edge = ((1.0 - r2.sqrt()) * RES as f32 * 0.5).clamp(0.0, 1.0);
            let a = (edge * 255.0) as u8;
            let c = Color32::from_rgb(lut.encode(s[0]), lut.encode(s[1]), lut.encode(s[2]));
            px[y * RES + x] = Color32::from_rgba_unmultiplied(c.r(), c.g(), c.b(), a);
        }
    }
    ColorImage::new([RES, RES], px)
}

/// Shows the widget at `size` points; a drag changes `light`'s direction.
/// `estimate` is the estimated light's unit direction, `gain` the display
/// brightness of shading (1 / a typical shading level of the scene).
pub fn light_sphere_ui(
    ui: &mut egui::Ui,
    light: &mut LightEdit,
    estimate: Option<Vec3>,
    gain: f32,
    size: f32,
) -> egui::Response {
    let (rect, mut response) = ui.allocate_exact_size(Vec2::splat(size), Sense::drag());
    response.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Slider, true, LABEL));
    let to_unit = |p: Pos2| {
        let c = rect.center();
        Vec2::new((p.x - c.x) / (size / 2.0), -(p.y - c.y) / (size / 2.0))
    };
    if response.dragged() || response.drag_started() {
        if let Some(p) = response.interact_pointer_pos() {
            let d = direction_at(to_unit(p), light.is_behind());
            let new = light.with_direction(d);
            if new != *light {
                *light = new;
                response.mark_changed();
            }
        }
    }
    if ui.is_rect_visible(rect) {
        let lut = SrgbLut::default();
        let tex = ui.ctx().load_texture_cached(
            "relight-light-sphere",
            response.id.with("sphere"),
            sphere_image(light, gain, &lut),
            TextureOptions::LINEAR,
        );
        let painter = ui.painter_at(rect.expand(4.0));
        painter.circle_filled(rect.center(), size / 2.0 + 1.0, Color32::from_gray(20));
        painter.image(
            tex.id(),
            rect,
            egui::Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
            Color32::WHITE,
        );
        let to_screen = |d: Vec3| rect.center() + Vec2::new(d.x, -d.y) * (size / 2.0);
        if let Some(e) = estimate {
            painter.circle_stroke(
                to_screen(e),
                6.0,
                Stroke::new(2.0, Color32::from_rgb(255, 170, 40)),
            );
        }
        let d = Vec3::from(light.direction);
        let blue = Color32::from_rgb(40, 140, 255);
        if light.is_behind() {
            // Hollow: on the far side of the sphere.
            painter.circle_stroke(to_screen(d), 4.5, Stroke::new(2.5, blue));
        } else {
            painter.circle_filled(to_screen(d), 4.5, blue);
            painter.circle_stroke(to_screen(d), 4.5, Stroke::new(1.5, Color32::WHITE));
        }
    }
    if response.dragged() {
        // No tooltip over the sliders while dragging.
        return response;
    }
    response.on_hover_text(
        "Drag to point the light. Blue dot: current light (hollow: behind the object); orange ring: estimated light.",
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn directions_from_the_widget() {
        assert!((direction_at(Vec2::ZERO, false) - Vec3::Z).length() < 1e-6);
        let d = direction_at(Vec2::new(0.6, 0.0), false);
        assert!((d - Vec3::new(0.6, 0.0, 0.8)).length() < 1e-6);
        let b = direction_at(Vec2::new(0.6, 0.0), true);
        assert!((b - Vec3::new(0.6, 0.0, -0.8)).length() < 1e-6);
        // Outside the disc: grazing light in that direction, on either side.
        for behind in [false, true] {
            let g = direction_at(Vec2::new(0.0, -3.0), behind);
            assert_eq!(g, Vec3::new(0.0, -1.0, 0.0));
            // The side is kept: a later drag inside the disc stays there.
            let l = LightEdit::default().with_direction(g);
            assert_eq!(l.is_behind(), behind);
            assert_eq!(l.switched_side().is_behind(), !behind);
        }
    }

    #[test]
    fn sphere_is_lit_on_the_light_side() {
        let lut = SrgbLut::default();
        let l = LightEdit::default().with_direction(Vec3::new(-1.0, 0.0, 0.3));
        let img = sphere_image(&l, 1.0, &lut);
        let left = img.pixels[(RES / 2) * RES + RES / 5];
        let right = img.pixels[(RES / 2) * RES + RES * 4 / 5];
        assert!(left.r() > right.r() + 40, "{left:?} {right:?}");
        assert_eq!(img.pixels[0].a(), 0);
    }

    #[test]
    fn a_back_light_lights_only_the_rim_on_its_side() {
        let lut = SrgbLut::default();
        let front = LightEdit::default().with_direction(Vec3::new(-0.6, 0.0, 0.8));
        let back = front.switched_side();
        let (f, b) = (
            sphere_image(&front, 1.0, &lut),
            sphere_image(&back, 1.0, &lut),
        );
        let centre = (RES / 2) * RES + RES / 2;
        let left_rim = (RES / 2) * RES + 2;
        let right_rim = (RES / 2) * RES + RES - 3;
        // Behind, the centre gets the ambient term only; the rim toward the light is lit.
        assert!(
            f.pixels[centre].r() > b.pixels[centre].r() + 40,
            "{:?} {:?}",
            f.pixels[centre],
            b.pixels[centre]
        );
        assert!(
            b.pixels[left_rim].r() > b.pixels[centre].r() + 20,
            "{:?} {:?}",
            b.pixels[left_rim],
            b.pixels[centre]
        );
        assert!(
            b.pixels[left_rim].r() > b.pixels[right_rim].r(),
            "{:?} {:?}",
            b.pixels[left_rim],
            b.pixels[right_rim]
        );
    }
}
