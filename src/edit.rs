//! The editor's editable state: what one undo step restores and a project
//! file saves (placement, light, albedo controls, re-shading switch). No pixels.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::compose::Placement;
use crate::harmonize::AlbedoEdit;
use crate::light::{Light, LightColors};
use crate::shadow::ShadowSettings;

/// The light the user edits: the paper's directional + ambient model, plus a
/// colour for each part (white = the paper's model; the colours tint the
/// object's shading, see [`LightEdit::tint`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightEdit {
    /// Unit direction toward the light, camera space (x right, y up, z toward
    /// the viewer). The estimate is in the front hemisphere (`z >= 0`, DESIGN
    /// §1); the user may also put the light behind the object (`z < 0`: a
    /// back light, rim-lit object, shadow falling toward the camera).
    pub direction: [f32; 3],
    /// Directional strength `|l|`, shading units.
    pub strength: f32,
    /// Ambient term `c >= 0`, shading units.
    pub ambient: f32,
    /// Linear RGB colour of the directional light.
    pub color: [f32; 3],
    /// Linear RGB colour of the ambient light.
    pub ambient_color: [f32; 3],
}

impl Default for LightEdit {
    fn default() -> Self {
        Self::from_light(&Light::default())
    }
}

impl LightEdit {
    /// The editable form of `light` (its colours included: white, or the
    /// ones the fit estimated from the background's RGB shading).
    #[must_use]
    pub fn from_light(light: &Light) -> Self {
        let d = light.unit_direction();
        Self {
            direction: [d.x, d.y, d.z],
            strength: light.strength(),
            ambient: light.ambient,
            color: light.color,
            ambient_color: light.ambient_color,
        }
    }

    /// The pipeline's light (`l = direction * strength`, `c = ambient`, the colours).
    #[must_use]
    pub fn light(&self) -> Light {
        Light::new(Vec3::from(self.direction), self.strength, self.ambient)
            .with_colors(self.colors())
    }

    /// The colours of the two terms, scaled to unit luminance (DESIGN §1;
    /// what a light record holds, so an edit and its exported `light.json`
    /// relight alike; black or invalid is white).
    #[must_use]
    pub fn colors(&self) -> LightColors {
        LightColors {
            direct: crate::light::unit_luminance(self.color),
            ambient: crate::light::unit_luminance(self.ambient_color),
        }
    }

    /// Whether both colours are white (the shading is then one channel).
    #[must_use]
    pub fn is_white(&self) -> bool {
        self.colors() == LightColors::default()
    }

    /// Per-channel factor that turns the object's grey shading `d + c`
    /// into coloured shading ([`crate::light::tint`]).
    #[inline]
    #[must_use]
    pub fn tint(&self, d: f32, c: f32) -> [f32; 3] {
        crate::light::tint(self.colors(), d, c)
    }

    /// The same light with a new unit direction (normalised; zero or not
    /// finite points at the viewer). Either hemisphere.
    #[must_use]
    pub fn with_direction(mut self, d: Vec3) -> Self {
        // `normalize_or` falls back on a zero or non-finite vector.
        let d = d.normalize_or(Vec3::Z);
        self.direction = [d.x, d.y, d.z];
        self
    }

    /// Whether the light is behind the object: `z < 0`, or a grazing light
    /// (`z = -0.0`) that came from behind, so a drag past the light
    /// sphere's rim keeps the light's side.
    #[must_use]
    pub fn is_behind(&self) -> bool {
        self.direction[2].is_sign_negative()
    }

    /// The same light moved to the other side of the object, in front of it
    /// or behind it (`z` mirrored; `x` and `y` keep their ratio). A grazing
    /// light (`|z|` below [`MIN_SIDE_Z`]) moves to `|z| =` [`MIN_SIDE_Z`], so
    /// the switch always visibly changes sides.
    #[must_use]
    pub fn switched_side(self) -> Self {
        let d = Vec3::from(self.direction);
        let z = if self.is_behind() { 1.0 } else { -1.0 } * d.z.abs().max(MIN_SIDE_Z);
        let xy = glam::Vec2::new(d.x, d.y);
        let r = (1.0 - z * z).max(0.0).sqrt();
        let xy = xy.try_normalize().map_or(glam::Vec2::ZERO, |v| v * r);
        self.with_direction(Vec3::new(xy.x, xy.y, z))
    }
}

/// The smallest `|z|` a light has after [`LightEdit::switched_side`] (about 17 degrees off the image plane).
pub const MIN_SIDE_Z: f32 = 0.3;

/// Albedo harmonization controls: the automatic estimate (on/off, how far)
/// and hand adjustments applied on top of it (or on top of the identity when
/// automatic is off).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlbedoControls {
    /// Use the statistics-matching estimate.
    pub auto: bool,
    /// How far (0..1) the estimate moves the object's statistics.
    pub auto_strength: f32,
    /// Exposure change in stops, added to the estimate's.
    pub exposure: f32,
    /// Saturation multiplier, times the estimate's.
    pub saturation: f32,
    /// White balance, blue (-) to yellow (+), in stops between red and blue.
    pub temperature: f32,
    /// White balance, green (-) to magenta (+), in stops of green.
    pub tint: f32,
    /// Tone-curve exponent multiplier (>1 more contrast), times the estimate's.
    pub curve: f32,
    /// The parts of the estimate that apply (`None`: the harmonizer's
    /// default for the layers, [`crate::harmonize::AlbedoHarmonizer::default_parts`];
    /// projects saved before it existed read `None`).
    #[serde(default)]
    pub parts: Option<crate::harmonize::AlbedoParts>,
}

impl Default for AlbedoControls {
    fn default() -> Self {
        Self {
            auto: true,
            auto_strength: 0.5,
            exposure: 0.0,
            saturation: 1.0,
            temperature: 0.0,
            tint: 0.0,
            curve: 1.0,
            parts: None,
        }
    }
}

impl AlbedoControls {
    /// The edit applied: `estimate` (when `auto`; else the identity with the
    /// estimate's pivot) combined with the hand adjustments.
    #[must_use]
    pub fn resolve(&self, estimate: &AlbedoEdit) -> AlbedoEdit {
        let base = if self.auto {
            *estimate
        } else {
            AlbedoEdit {
                pivot: estimate.pivot,
                ..AlbedoEdit::default()
            }
        };
        let t = self.temperature.clamp(-4.0, 4.0);
        let g = self.tint.clamp(-4.0, 4.0);
        let manual = [2f32.powf(t / 2.0), 2f32.powf(-g / 2.0), 2f32.powf(-t / 2.0)];
        let mut wb = [0, 1, 2].map(|k| base.white_balance[k] * manual[k]);
        let l = crate::color::luminance(wb).max(1e-6);
        wb = wb.map(|v| v / l);
        AlbedoEdit {
            white_balance: wb,
            curve: (base.curve * self.curve).clamp(0.05, 20.0),
            exposure: base.exposure + self.exposure,
            saturation: (base.saturation * self.saturation).max(0.0),
            pivot: base.pivot,
        }
    }

    /// The albedo side of a relight under these controls: `harmonizer`'s
    /// automatic estimate ([`crate::pipeline::auto_albedo_edit`]; the `albedo`
    /// slot's) with the hand adjustments on top ([`Self::resolve`]). When the
    /// estimate fails (a network's error), the hand adjustments still apply,
    /// on the identity, and the error comes back beside the result.
    #[must_use]
    pub fn albedo(
        &self,
        harmonizer: &dyn crate::harmonize::AlbedoHarmonizer,
        object: &crate::pipeline::ObjectAnalysis,
    ) -> (crate::pipeline::AlbedoResult, Option<crate::Error>) {
        let (estimate, error) = match crate::pipeline::auto_albedo_edit(
            harmonizer,
            object,
            self.auto_strength,
            self.parts,
        ) {
            Ok(e) => (e, None),
            Err(e) => (AlbedoEdit::default(), Some(e)),
        };
        let edit = self.resolve(&estimate);
        (crate::pipeline::apply_albedo(object, estimate, edit), error)
    }

    /// Whether the hand adjustments are all neutral.
    #[must_use]
    pub fn is_neutral(&self) -> bool {
        let d = Self::default();
        self.exposure == d.exposure
            && self.saturation == d.saturation
            && self.temperature == d.temperature
            && self.tint == d.tint
            && self.curve == d.curve
    }
}

/// Everything one undo step restores.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Edit {
    /// Where the object sits, in full-resolution background pixels.
    pub placement: Placement,
    pub light: LightEdit,
    pub albedo: AlbedoControls,
    /// Run the re-shading stage (off: the Lambertian shading is shown, to compare).
    pub reshading: bool,
    /// The object's shadow (projects saved before it existed read the default).
    #[serde(default)]
    pub shadow: ShadowSettings,
    /// Share of the object photo's fine shading kept on the object
    /// ([`crate::fine_shading`]; "Photo detail"); `None`: the
    /// decomposition's default. Changing it analyses the object again.
    #[serde(default)]
    pub fine_shading: Option<f32>,
}

impl Default for Edit {
    fn default() -> Self {
        Self {
            placement: Placement {
                center: [0.0, 0.0],
                scale: 1.0,
            },
            light: LightEdit::default(),
            albedo: AlbedoControls::default(),
            reshading: true,
            shadow: ShadowSettings::default(),
            fine_shading: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn white_light_round_trips_and_has_unit_tint() {
        let l = Light::new(Vec3::new(0.3, 0.5, 0.8), 1.7, 0.25);
        let e = LightEdit::from_light(&l);
        let back = e.light();
        assert!((back.direction - l.direction).length() < 1e-5);
        assert!((back.ambient - l.ambient).abs() < 1e-6);
        assert!(e.is_white());
        assert_eq!(e.tint(0.4, 0.2), [1.0; 3]);
    }

    #[test]
    fn coloured_tint_mixes_by_share() {
        let e = LightEdit {
            color: [1.0, 0.5, 0.0],
            ambient_color: [0.0, 0.5, 1.0],
            ..LightEdit::default()
        };
        // All direct: the light colour; all ambient: the ambient colour
        // (each at unit luminance, as a light record holds it).
        let unit = crate::light::unit_luminance;
        assert_eq!(e.tint(1.0, 0.0), unit([1.0, 0.5, 0.0]));
        assert_eq!(e.tint(0.0, 1.0), unit([0.0, 0.5, 1.0]));
        assert_eq!(e.tint(0.0, 0.0), [1.0; 3]);
        assert!((crate::color::luminance(e.colors().direct) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn neutral_controls_give_the_estimate() {
        let est = AlbedoEdit {
            white_balance: [1.1, 0.95, 1.0],
            curve: 1.2,
            exposure: 0.4,
            saturation: 0.9,
            pivot: 0.3,
        };
        let c = AlbedoControls::default();
        let r = c.resolve(&est);
        assert!((r.exposure - 0.4).abs() < 1e-6 && (r.curve - 1.2).abs() < 1e-6);
        let l = crate::color::luminance(r.white_balance);
        assert!((l - 1.0).abs() < 1e-5);
        let off = AlbedoControls {
            auto: false,
            exposure: 1.0,
            ..c
        };
        let r = off.resolve(&est);
        assert_eq!(r.exposure, 1.0);
        assert_eq!(r.curve, 1.0);
        assert_eq!(r.pivot, 0.3);
    }

    #[test]
    fn the_albedo_parts_pick_what_the_automatic_estimate_moves() {
        use crate::buffer::Rgb;
        use crate::harmonize::{AlbedoParts, StatisticsHarmonizer};
        // A red object in a blue room, decomposed with RGB shading.
        let mut object = crate::pipeline::ObjectAnalysis::red_in_blue_room();
        let (w, h) = (object.mask.width, object.mask.height);
        object.intrinsic.tint = Some(Rgb::filled(w, h, [1.0; 3]));
        let c = AlbedoControls {
            auto_strength: 1.0,
            ..AlbedoControls::default()
        };
        let (kept, err) = c.albedo(&StatisticsHarmonizer, &object);
        assert!(err.is_none() && kept.estimate.is_identity(), "{kept:?}");
        let all = AlbedoControls {
            parts: Some(AlbedoParts::ALL),
            ..c
        };
        let (moved, _) = all.albedo(&StatisticsHarmonizer, &object);
        assert!(
            moved.estimate.white_balance != [1.0; 3],
            "{:?}",
            moved.estimate
        );
        // A project saved before the parts existed reads the default.
        let mut v = serde_json::to_value(c).unwrap();
        v.as_object_mut().unwrap().remove("parts");
        let back: AlbedoControls = serde_json::from_value(v).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn a_direction_is_normalised_and_may_point_behind_the_object() {
        let e = LightEdit::default().with_direction(Vec3::new(1.0, 0.0, -1.0));
        assert!(e.is_behind());
        assert!((Vec3::from(e.direction) - Vec3::new(1.0, 0.0, -1.0).normalize()).length() < 1e-6);
        for bad in [
            Vec3::ZERO,
            Vec3::new(f32::NAN, 0.0, 1.0),
            Vec3::splat(f32::INFINITY),
        ] {
            assert_eq!(
                LightEdit::default().with_direction(bad).direction,
                [0.0, 0.0, 1.0]
            );
        }
    }

    #[test]
    fn switching_sides_mirrors_the_light_through_the_image_plane() {
        let front = LightEdit::default().with_direction(Vec3::new(0.6, 0.0, 0.8));
        let back = front.switched_side();
        assert!((Vec3::from(back.direction) - Vec3::new(0.6, 0.0, -0.8)).length() < 1e-6);
        let again = back.switched_side();
        assert!((Vec3::from(again.direction) - Vec3::from(front.direction)).length() < 1e-6);
        assert_eq!(
            (back.strength, back.ambient),
            (front.strength, front.ambient)
        );
        // A grazing light from the upper right goes behind at |z| = MIN_SIDE_Z, same side and height ratio.
        let grazing = LightEdit::default().with_direction(Vec3::new(0.6, 0.8, 0.0));
        let b = Vec3::from(grazing.switched_side().direction);
        assert!((b.z + MIN_SIDE_Z).abs() < 1e-6, "{b}");
        assert!(
            (b.x / b.y - 0.75).abs() < 1e-5 && (b.length() - 1.0).abs() < 1e-5,
            "{b}"
        );
        // Straight at the viewer: straight away from it.
        let at = LightEdit::default().with_direction(Vec3::Z).switched_side();
        assert_eq!(at.direction, [0.0, 0.0, -1.0]);
    }
}
