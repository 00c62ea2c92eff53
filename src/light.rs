//! The paper's parametric light (section 4.1): a directional vector `l`
//! (its length is the directional strength) and an ambient term `c`, fitted to
//! a background's shading and normals by exact constrained least squares.
//!
//! Model fitted: `S = n . l + c` (linear, no clamp, as in the paper), subject to
//! `l_z >= 0` (light in the outward hemisphere, toward the viewer) and `c >= 0`.
//! With four unknowns the constrained problem is solved exactly: the normal
//! equations are solved on each of the four faces of the feasible set (no bound
//! active, `l_z = 0`, `c = 0`, both) and the feasible solution of least cost is
//! the optimum (the problem is a convex QP; its minimiser is the unconstrained
//! minimiser of the face it lies on). No iterative optimiser is involved.
//!
//! Each term has a colour (DESIGN §1): `S = col_l max(n . l, 0) + col_c c`
//! per channel, the colours of unit luminance so that `l` and `c` keep their
//! meaning in luminance. [`fit_light_colors`] estimates them from a
//! background's RGB shading once the direction is fitted on its luminance.

// Small dense matrix code reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use glam::Vec3;
use rayon::prelude::*;

use crate::buffer::{Normals, Plane, Rgb};
use crate::error::{Error, Result};

/// White: the paper's colourless light.
pub const WHITE: [f32; 3] = [1.0; 3];

fn white() -> [f32; 3] {
    WHITE
}

/// A directional light plus ambient, in camera space (x right, y up, z toward the viewer).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Light {
    /// Direction toward the light, scaled by the directional strength.
    pub direction: Vec3,
    /// Ambient term `c >= 0`, in shading units.
    pub ambient: f32,
    /// Linear RGB colour of the directional term (white by default).
    #[serde(default = "white")]
    pub color: [f32; 3],
    /// Linear RGB colour of the ambient term (white by default).
    #[serde(default = "white")]
    pub ambient_color: [f32; 3],
}

impl Default for Light {
    /// A white frontal, slightly raised light of strength 0.8 with ambient 0.2.
    fn default() -> Self {
        Self::new(Vec3::new(0.0, 0.3, 1.0), 0.8, 0.2)
    }
}

/// The colours of the two light terms (linear RGB; white is the paper's model).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightColors {
    pub direct: [f32; 3],
    pub ambient: [f32; 3],
}

impl Default for LightColors {
    fn default() -> Self {
        Self {
            direct: WHITE,
            ambient: WHITE,
        }
    }
}

/// Per-channel factor that turns grey shading `d + c` into coloured shading
/// `direct * d + ambient * c`: `(direct_k d + ambient_k c) / (d + c)`, 1
/// where `d + c = 0`. `d = max(n . l, 0)` is the directional share.
#[inline]
#[must_use]
pub fn tint(colors: LightColors, d: f32, c: f32) -> [f32; 3] {
    let s = d + c;
    if s <= 1e-8 || !s.is_finite() {
        return WHITE;
    }
    [0, 1, 2].map(|k| (colors.direct[k] * d + colors.ambient[k] * c) / s)
}

impl Light {
    /// A white light from a direction (normalised here) and a strength.
    #[must_use]
    pub fn new(direction: Vec3, strength: f32, ambient: f32) -> Self {
        Self {
            direction: direction.normalize_or(Vec3::Z) * strength.max(0.0),
            ambient: ambient.max(0.0),
            color: WHITE,
            ambient_color: WHITE,
        }
    }

    /// The same light with other colours.
    #[must_use]
    pub fn with_colors(mut self, colors: LightColors) -> Self {
        self.color = colors.direct;
        self.ambient_color = colors.ambient;
        self
    }

    /// The colours of its two terms.
    #[must_use]
    pub fn colors(&self) -> LightColors {
        LightColors {
            direct: self.color,
            ambient: self.ambient_color,
        }
    }

    /// Whether both terms are white (the shading is then one channel).
    #[must_use]
    pub fn is_white(&self) -> bool {
        self.colors() == LightColors::default()
    }

    /// The colour factor of the shading at a surface of normal `n` ([`tint`]).
    #[inline]
    #[must_use]
    pub fn tint_at(&self, n: Vec3) -> [f32; 3] {
        if self.is_white() {
            return WHITE;
        }
        tint(self.colors(), n.dot(self.direction).max(0.0), self.ambient)
    }

    /// Directional strength `|l|`.
    #[must_use]
    pub fn strength(&self) -> f32 {
        self.direction.length()
    }

    /// Unit direction toward the light; `+z` when the strength is zero.
    #[must_use]
    pub fn unit_direction(&self) -> Vec3 {
        self.direction.normalize_or(Vec3::Z)
    }

    /// The `--light-json` record: `{"direction":[x,y,z], "strength":s,
    /// "ambient":c, "color":[r,g,b], "ambient_color":[r,g,b]}`.
    #[must_use]
    pub fn to_json(&self) -> LightJson {
        let d = self.unit_direction();
        LightJson {
            direction: [d.x, d.y, d.z],
            strength: self.strength(),
            ambient: self.ambient,
            color: self.color,
            ambient_color: self.ambient_color,
        }
    }
}

/// Serialised form of a [`Light`] (DESIGN §1 and §5). The colours are
/// linear RGB of unit luminance when estimated; a record without them
/// (written before they existed) reads as white.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LightJson {
    pub direction: [f32; 3],
    pub strength: f32,
    pub ambient: f32,
    #[serde(default = "white")]
    pub color: [f32; 3],
    #[serde(default = "white")]
    pub ambient_color: [f32; 3],
}

/// Largest strength or ambient a light record may hold (shading units; a
/// photo's are around 1).
pub const MAX_LEVEL: f32 = 1e6;

impl LightJson {
    /// Reads a light record (`--light-from`; the `light.json` relight
    /// writes) into a [`Light`]: every value finite, the direction not zero,
    /// strength and ambient >= 0, colours >= 0 and not black (scaled to unit
    /// luminance). Missing colours are white.
    pub fn parse(text: &str) -> Result<Light> {
        let j: LightJson =
            serde_json::from_str(text).map_err(|e| Error::Invalid(format!("light record: {e}")))?;
        let mut all = j
            .direction
            .iter()
            .chain(&j.color)
            .chain(&j.ambient_color)
            .chain([&j.strength, &j.ambient]);
        if !all.all(|v| v.is_finite()) {
            return Err(Error::Invalid("light record: a value is not finite".into()));
        }
        let d = Vec3::from_array(j.direction);
        let len = d.length();
        if !len.is_finite() || len < 1e-6 {
            return Err(Error::Invalid(
                "light record: the direction is zero or out of range".into(),
            ));
        }
        if !(0.0..=MAX_LEVEL).contains(&j.strength) || !(0.0..=MAX_LEVEL).contains(&j.ambient) {
            return Err(Error::Invalid(format!(
                "light record: strength and ambient must be in 0..={MAX_LEVEL}"
            )));
        }
        let unit = |c: [f32; 3], what: &str| -> Result<[f32; 3]> {
            let l = crate::color::luminance(c);
            if c.iter().any(|&v| v < 0.0) || l <= 1e-6 || !l.is_finite() {
                return Err(Error::Invalid(format!(
                    "light record: {what} must be >= 0 and not black"
                )));
            }
            Ok(c.map(|v| v / l))
        };
        Ok(
            Light::new(d, j.strength, j.ambient).with_colors(LightColors {
                direct: unit(j.color, "color")?,
                ambient: unit(j.ambient_color, "ambient_color")?,
            }),
        )
    }
}

/// Where the light the object is relit under came from. The re-shading
/// network treats the two differently: an estimate's strength and ambient may
/// be off (the network corrects the object's shading level from the scene);
/// with a light the user set, the network stays near the level the user chose
/// and adds shadows, occlusion and interreflection.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LightOrigin {
    /// Fitted to the background by the app.
    #[default]
    Estimated,
    /// Set or edited by the user (`--light`, `--strength`, `--ambient`, the
    /// editor's light controls).
    Set,
}

/// A fitted light and how well it explains the shading.
#[derive(Clone, Copy, Debug)]
pub struct LightFit {
    pub light: Light,
    /// Number of pixels that entered the fit.
    pub valid_pixels: usize,
    /// Root-mean-square residual of `S - (n . l + c)` over those pixels.
    pub rms: f32,
}

/// Valid-pixel rule of the paper's code: the pixel's mean linear RGB lies in
/// `(0.05, 0.95)` (neither too dark for the shading to be reliable nor
/// clipped), and it is outside `exclude` (the inserted object, soft mask,
/// excluded where > 0). Returns 0/1 weights.
#[must_use]
pub fn valid_pixels(image: &Rgb, exclude: Option<&Plane>) -> Plane {
    let mut w = image.map(|p| {
        let m = (p[0] + p[1] + p[2]) / 3.0;
        if m > 0.05 && m < 0.95 {
            1.0
        } else {
            0.0
        }
    });
    if let Some(ex) = exclude {
        w.data.par_iter_mut().zip(&ex.data).for_each(|(w, &a)| {
            if a > 0.0 {
                *w = 0.0;
            }
        });
    }
    w
}

/// Fewest pixels a fit accepts.
pub const MIN_FIT_PIXELS: usize = 16;

/// Least-squares sums of a fit with `K` unknowns: `(M, b, sum w s^2, pixels, sum w)`.
type Sums<const K: usize> = ([[f64; K]; K], [f64; K], f64, usize, f64);

/// Weighted normal equations of `shading ~ theta . features(n)` over pixels
/// with `weight > 0` (an error below [`MIN_FIT_PIXELS`]). Accumulated in f64
/// over fixed chunks summed in order, so the result does not depend on how
/// rayon splits the work (a near-singular fit must be repeatable).
fn normal_equations<const K: usize>(
    shading: &Plane,
    normals: &Normals,
    weight: &Plane,
    features: impl Fn(Vec3) -> [f64; K] + Sync,
) -> Result<Sums<K>> {
    if (shading.width, shading.height) != (normals.width, normals.height)
        || (shading.width, shading.height) != (weight.width, weight.height)
    {
        return Err(Error::Invalid(
            "light fit: shading, normals and weights differ in size".into(),
        ));
    }
    const CHUNK: usize = 4096;
    let partials: Vec<Sums<K>> = shading
        .data
        .par_chunks(CHUNK)
        .zip(normals.data.par_chunks(CHUNK))
        .zip(weight.data.par_chunks(CHUNK))
        .map(|((s, n), w)| {
            let mut acc: Sums<K> = ([[0.0; K]; K], [0.0; K], 0.0, 0, 0.0);
            for ((&s, nrm), &w) in s.iter().zip(n).zip(w) {
                if w > 0.0 && s.is_finite() && nrm.is_finite() {
                    let x = features(*nrm);
                    let (w, s) = (f64::from(w), f64::from(s));
                    for i in 0..K {
                        for j in i..K {
                            acc.0[i][j] += w * x[i] * x[j];
                        }
                        acc.1[i] += w * x[i] * s;
                    }
                    acc.2 += w * s * s;
                    acc.3 += 1;
                    acc.4 += w;
                }
            }
            acc
        })
        .collect();
    let mut total: Sums<K> = ([[0.0; K]; K], [0.0; K], 0.0, 0, 0.0);
    for p in &partials {
        for i in 0..K {
            for j in 0..K {
                total.0[i][j] += p.0[i][j];
            }
            total.1[i] += p.1[i];
        }
        total.2 += p.2;
        total.3 += p.3;
        total.4 += p.4;
    }
    if total.3 < MIN_FIT_PIXELS {
        return Err(Error::Invalid(format!(
            "light fit: only {} valid background pixels (need {MIN_FIT_PIXELS}; the image may be too dark or clipped)",
            total.3
        )));
    }
    for i in 0..K {
        for j in 0..i {
            total.0[i][j] = total.0[j][i];
        }
    }
    Ok(total)
}

/// Fits `(l, c)` to `shading ~ n . l + c` over pixels with `weight > 0`
/// (weights are used as least-squares weights), subject to `l_z >= 0`, `c >= 0`.
pub fn fit_light(shading: &Plane, normals: &Normals, weight: &Plane) -> Result<LightFit> {
    let (m, b, ss, count, wsum) = normal_equations(shading, normals, weight, |n| {
        [f64::from(n.x), f64::from(n.y), f64::from(n.z), 1.0]
    })?;
    // Where the normals leave the fit undetermined (e.g. a layout prior with
    // only a wall and a floor says nothing about horizontal light, nor how to
    // split frontal light from ambient), a weak Tikhonov term picks the
    // solution nearest a neutral light: 60% of the mean shading as directional
    // light from above-front (30 degrees up), 40% as ambient. Its weight is
    // 1e-5 of the data's, so it does not bias directions the data determines.
    let mean_s = b[3] / wsum.max(1e-12);
    let prior = [0.0, 0.6 * mean_s * 0.5, 0.6 * mean_s * 0.866, 0.4 * mean_s];
    let trace: f64 = (0..4).map(|i| m[i][i]).sum();
    let lambda = 1e-5 * trace / 4.0 + 1e-12;
    let (mut mp, mut bp) = (m, b);
    for i in 0..4 {
        mp[i][i] += lambda;
        bp[i] += lambda * prior[i];
    }
    let theta = solve_bounded(&mp, &bp);
    let cost = quad_cost(&m, &b, &theta) + ss;
    let light = Light {
        direction: Vec3::new(theta[0] as f32, theta[1] as f32, theta[2] as f32),
        ambient: theta[3] as f32,
        color: WHITE,
        ambient_color: WHITE,
    };
    Ok(LightFit {
        light,
        valid_pixels: count,
        rms: (cost.max(0.0) / wsum).sqrt() as f32,
    })
}

/// `fit` with its direction replaced by `direction` (normalised, and moved
/// into the outward hemisphere `z >= 0` as DESIGN §1 asks), its
/// strength and ambient kept, and its residual recomputed for the new light
/// under the rendered model `S ~ s max(n . d, 0) + c`: how a learned
/// direction enters ([`LightEstimator`]). The level stays the least-squares
/// fit's because a fit of only strength and ambient along a given direction
/// was measured worse: on the layout prior's floor and wall, cast shadows
/// and texture in the shading make it put all the light into ambient (a
/// flat object; `cone_org.jpeg`) or none (held-out "select" composites:
/// 15.28 dB, against 15.54 dB keeping the fit's level; README "Learned
/// light").
pub fn with_direction(
    fit: LightFit,
    direction: Vec3,
    shading: &Plane,
    normals: &Normals,
    weight: &Plane,
) -> Result<LightFit> {
    let d = direction.normalize_or_zero();
    if !d.is_finite() || d == Vec3::ZERO {
        return Err(Error::Invalid(
            "light fit: the light direction is zero or not finite".into(),
        ));
    }
    // In the outward hemisphere, `l_z >= 0`, as the fit's (DESIGN §1): a
    // network's light from behind keeps its side and height, at z = 0.
    let d = Vec3::new(d.x, d.y, d.z.max(0.0))
        .try_normalize()
        .unwrap_or(Vec3::Z);
    let (m, b, ss, count, wsum) = normal_equations(shading, normals, weight, |n| {
        [f64::from(n.dot(d).max(0.0)), 1.0]
    })?;
    let light = Light {
        // A strength of exactly 0 would lose the direction (a zero vector
        // reads as +z); a vanishing one keeps it for the editor and the shadow.
        direction: d * fit.light.strength().max(1e-9),
        ..fit.light
    };
    let theta = [f64::from(light.strength()), f64::from(light.ambient)];
    Ok(LightFit {
        light,
        valid_pixels: count,
        rms: ((quad_cost(&m, &b, &theta) + ss).max(0.0) / wsum).sqrt() as f32,
    })
}

/// Estimates a background's light from its image and its decomposition: the
/// `light` stage. The classical [`FittedLight`] fits everything to the
/// shading; a learned one (`infer::adapters::light`) reads the direction
/// from the image and keeps the fit's level ([`with_direction`]).
pub trait LightEstimator: Send + Sync {
    /// A short name for messages and `relight models`.
    fn name(&self) -> &str;

    /// The light of `image` (linear RGB) from its `shading` (luminance) and
    /// `normals`, over the pixels with `valid > 0`.
    fn estimate(
        &self,
        image: &Rgb,
        shading: &Plane,
        normals: &Normals,
        valid: &Plane,
    ) -> Result<LightFit>;
}

/// The classical light stage: [`fit_light`] on the shading and normals
/// alone (the image is not read).
#[derive(Clone, Copy, Debug, Default)]
pub struct FittedLight;

impl LightEstimator for FittedLight {
    fn name(&self) -> &str {
        "classical least-squares fit"
    }

    fn estimate(
        &self,
        _image: &Rgb,
        shading: &Plane,
        normals: &Normals,
        valid: &Plane,
    ) -> Result<LightFit> {
        fit_light(shading, normals, valid)
    }
}

/// Most a fitted colour channel may differ from the luminance, either way:
/// a fit on a few pixels must not invent a neon light.
pub const MAX_COLOR_GAIN: f32 = 3.0;

/// How much the light term must vary over the pixels before the two
/// colours split: the squared coefficient of variation of `max(n . l, 0)`
/// (cv²) at which the fitted pair keeps half its difference from the mean
/// colour; it keeps `cv⁴ / (cv⁴ + COLOR_SPLIT_CV2²)`.
/// The split is seen only through that variation. Where it is small (a wall
/// and a floor lit about equally) the fit reads two differently coloured
/// surfaces as two light colours, e.g. the demo room under the learned
/// light: ambient [3.3, 0.37, 0.37], a pink ball (cv² 0.003: keeps 1%).
/// A 35° cone of normals (cv² 0.29) keeps 99% of its split.
const COLOR_SPLIT_CV2: f64 = 0.03;

/// Estimates the colours of `light`'s two terms from a background's RGB
/// shading (`shading` its luminance, `tint` its colour per pixel, RGB
/// shading = `shading * tint`) over pixels with `weight > 0`, `light`
/// already fitted on the luminance. Per channel `k`, least squares of
/// `S_k ~ a_k max(n . l, 0) + b_k c`, with a weak ridge (0.5% of the data's
/// weight) toward the shading's mean colour, so a term the pixels barely
/// see (no ambient, or a light that reaches few pixels) takes the mean
/// colour. Then both move toward the mean colour as far as `n . l` varies
/// too little to tell them apart ([`COLOR_SPLIT_CV2`]). Each colour is
/// scaled to unit luminance and its channels bounded to
/// `1/MAX_COLOR_GAIN ..= MAX_COLOR_GAIN` (then renormalised). White when
/// the sizes differ or too few pixels qualify.
#[must_use]
pub fn fit_light_colors(
    shading: &Plane,
    tint: &Rgb,
    normals: &Normals,
    weight: &Plane,
    light: &Light,
) -> LightColors {
    let size = (shading.width, shading.height);
    if size != (tint.width, tint.height)
        || size != (normals.width, normals.height)
        || size != (weight.width, weight.height)
    {
        return LightColors::default();
    }
    let c = f64::from(light.ambient);
    // Normal equations of the two-term fit, shared by the channels.
    let (mut dd, mut dc, mut cc) = (0.0f64, 0.0f64, 0.0f64);
    let (mut ds, mut cs, mut sum_s) = ([0.0f64; 3], [0.0f64; 3], [0.0f64; 3]);
    let (mut sum_l, mut count) = (0.0f64, 0usize);
    let (mut sum_w, mut sum_d) = (0.0f64, 0.0f64);
    for i in 0..shading.data.len() {
        let (w, l, t, n) = (
            weight.data[i],
            shading.data[i],
            tint.data[i],
            normals.data[i],
        );
        if w <= 0.0 || !l.is_finite() || !n.is_finite() || t.iter().any(|v| !v.is_finite()) {
            continue;
        }
        let (w, l) = (f64::from(w), f64::from(l));
        let d = f64::from(n.dot(light.direction).max(0.0));
        sum_w += w;
        sum_d += w * d;
        dd += w * d * d;
        dc += w * d * c;
        cc += w * c * c;
        for k in 0..3 {
            let s = l * f64::from(t[k]);
            ds[k] += w * d * s;
            cs[k] += w * c * s;
            sum_s[k] += w * s;
        }
        sum_l += w * l;
        count += 1;
    }
    if count < MIN_FIT_PIXELS || sum_l <= 1e-12 {
        return LightColors::default();
    }
    let mean = sum_s.map(|v| v / sum_l);
    let lambda = 0.005 * (dd + cc) / 2.0 + 1e-12;
    let (a11, a12, a22) = (dd + lambda, dc, cc + lambda);
    let det = a11 * a22 - a12 * a12;
    let (mut direct, mut ambient) = ([0.0f32; 3], [0.0f32; 3]);
    for k in 0..3 {
        let (b1, b2) = (ds[k] + lambda * mean[k], cs[k] + lambda * mean[k]);
        let (x, y) = if det.abs() > 1e-18 {
            ((a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det)
        } else {
            (mean[k], mean[k])
        };
        direct[k] = x as f32;
        ambient[k] = y as f32;
    }
    let mean_d = sum_d / sum_w.max(1e-12);
    let cv2 = (dd / sum_w.max(1e-12) - mean_d * mean_d).max(0.0) / (mean_d * mean_d).max(1e-12);
    let keep = (cv2 * cv2 / (cv2 * cv2 + COLOR_SPLIT_CV2 * COLOR_SPLIT_CV2)) as f32;
    let mean_color = unit_color(mean.map(|v| v as f32), mean);
    let toward_mean = |c: [f32; 3]| {
        let c = unit_color(c, mean);
        unit_color(
            std::array::from_fn(|k| mean_color[k] + keep * (c[k] - mean_color[k])),
            mean,
        )
    };
    LightColors {
        direct: toward_mean(direct),
        ambient: toward_mean(ambient),
    }
}

/// `rgb` scaled to unit luminance, channels bounded by [`MAX_COLOR_GAIN`];
/// `fallback` (treated the same way) when `rgb` has no positive luminance.
fn unit_color(rgb: [f32; 3], fallback: [f64; 3]) -> [f32; 3] {
    let norm = |v: [f32; 3]| {
        let l = crate::color::luminance(v);
        (l > 1e-6 && l.is_finite()).then(|| v.map(|x| x / l))
    };
    let bound = |v: [f32; 3]| v.map(|x| x.clamp(1.0 / MAX_COLOR_GAIN, MAX_COLOR_GAIN));
    let fb = fallback.map(|v| v as f32);
    match norm(rgb.map(|x| x.max(0.0))).or_else(|| norm(fb)) {
        // Bounding moves the luminance a little: normalise once more.
        Some(v) => norm(bound(v)).unwrap_or(WHITE),
        None => WHITE,
    }
}

/// `theta^T M theta - 2 b^T theta` (the cost without the constant `sum w s^2`).
fn quad_cost<const K: usize>(m: &[[f64; K]; K], b: &[f64; K], t: &[f64; K]) -> f64 {
    let mut c = 0.0;
    for i in 0..K {
        for j in 0..K {
            c += t[i] * m[i][j] * t[j];
        }
        c -= 2.0 * b[i] * t[i];
    }
    c
}

/// Minimises the quadratic over `theta[2] >= 0`, `theta[3] >= 0` by enumerating active sets.
fn solve_bounded(m: &[[f64; 4]; 4], b: &[f64; 4]) -> [f64; 4] {
    // The caller's prior term already makes the system positive definite; this
    // guards the elimination against exact zeros only.
    let ridge = 1e-15;
    let mut best: Option<([f64; 4], f64)> = None;
    for fixed in [[false, false], [true, false], [false, true], [true, true]] {
        let free: Vec<usize> = (0..4)
            .filter(|&i| (i != 2 || !fixed[0]) && (i != 3 || !fixed[1]))
            .collect();
        let n = free.len();
        let mut a = [[0.0f64; 5]; 4];
        for (r, &i) in free.iter().enumerate() {
            for (c, &j) in free.iter().enumerate() {
                a[r][c] = m[i][j] + if i == j { ridge } else { 0.0 };
            }
            a[r][n] = b[i];
        }
        let Some(x) = gauss_solve(&mut a, n) else {
            continue;
        };
        let mut theta = [0.0f64; 4];
        for (r, &i) in free.iter().enumerate() {
            theta[i] = x[r];
        }
        if theta[2] < 0.0 || theta[3] < 0.0 {
            continue;
        }
        let cost = quad_cost(m, b, &theta);
        if best.is_none_or(|(_, c)| cost < c) {
            best = Some((theta, cost));
        }
    }
    // The face with both bounds active always has a feasible solution unless the
    // 2x2 system is singular, which the ridge prevents; fall back to zero.
    best.map_or([0.0; 4], |(t, _)| t)
}

/// Gaussian elimination with partial pivoting on an `n x (n+1)` augmented system.
fn gauss_solve(a: &mut [[f64; 5]; 4], n: usize) -> Option<[f64; 4]> {
    for col in 0..n {
        let pivot = (col..n).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() < 1e-300 {
            return None;
        }
        a.swap(col, pivot);
        for row in col + 1..n {
            let f = a[row][col] / a[col][col];
            for k in col..=n {
                a[row][k] -= f * a[col][k];
            }
        }
    }
    let mut x = [0.0f64; 4];
    for row in (0..n).rev() {
        let mut s = a[row][n];
        for k in row + 1..n {
            s -= a[row][k] * x[k];
        }
        x[row] = s / a[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Expresses a light fitted on a separately decomposed background in another
/// decomposition's shading units. Each decomposition fixes its own scale
/// (albedo and shading are only defined up to a factor), so the light is
/// scaled by `k = mean(S) / mean(max(n . l, 0) + c)` over the `valid` pixels
/// (the object's surroundings in its crop), clamped to [1/4, 4]: the light
/// then reproduces, on average, that decomposition's own `shading` there.
/// Unchanged when fewer than [`MIN_FIT_PIXELS`] pixels qualify.
#[must_use]
pub fn match_light_scale(
    light: &Light,
    normals: &Normals,
    shading: &Plane,
    valid: &Plane,
) -> Light {
    let (mut predicted, mut observed, mut n) = (0.0f64, 0.0f64, 0usize);
    for i in 0..valid.data.len() {
        if valid.data[i] > 0.0 {
            let nrm = normals.data[i];
            predicted += f64::from(nrm.dot(light.direction).max(0.0) + light.ambient);
            observed += f64::from(shading.data[i]);
            n += 1;
        }
    }
    if n < MIN_FIT_PIXELS || predicted <= 1e-9 {
        return *light;
    }
    let k = ((observed / predicted) as f32).clamp(0.25, 4.0);
    Light {
        direction: light.direction * k,
        ambient: light.ambient * k,
        ..*light
    }
}

/// A light colour scaled to unit luminance (DESIGN §1: the colour changes
/// the hue, not the strength); negative or non-finite channels count as 0,
/// and black is white.
#[must_use]
pub fn unit_luminance(c: [f32; 3]) -> [f32; 3] {
    let c = c.map(|v| if v.is_finite() { v.max(0.0) } else { 0.0 });
    let l = crate::color::luminance(c);
    if (l - 1.0).abs() < 1e-6 {
        c // already unit (white stays exactly white)
    } else if l > 1e-6 && l.is_finite() {
        c.map(|v| v / l)
    } else {
        WHITE
    }
}

/// Replaces parts of the estimated light.
#[derive(Clone, Copy, Debug, Default)]
pub struct LightOverride {
    /// The light vector `l` (direction scaled by strength).
    pub direction: Option<Vec3>,
    /// The directional strength `|l|`, applied after `direction`.
    pub strength: Option<f32>,
    /// The ambient term.
    pub ambient: Option<f32>,
    /// The directional term's colour (linear RGB, scaled to unit luminance).
    pub color: Option<[f32; 3]>,
    /// The ambient term's colour (linear RGB, scaled to unit luminance).
    pub ambient_color: Option<[f32; 3]>,
    /// Where the shadow of the object's top should fall, from its foot, in
    /// units of the object's height (image x right, y down): sets the
    /// light's direction as the editor's shadow tool does (`--shadow-tip`).
    pub shadow_tip: Option<glam::Vec2>,
}

impl LightOverride {
    /// Where a light with these overrides comes from: any override of the
    /// direction, strength or ambient makes it the user's
    /// ([`LightOrigin::Set`]; the network then keeps its level). A colour
    /// alone does not: the network sees the shading's luminance only.
    #[must_use]
    pub fn origin(&self) -> LightOrigin {
        if self.direction.is_none()
            && self.strength.is_none()
            && self.ambient.is_none()
            && self.shadow_tip.is_none()
        {
            LightOrigin::Estimated
        } else {
            LightOrigin::Set
        }
    }

    /// `light` with the overridden parts replaced.
    #[must_use]
    pub fn apply(&self, mut light: Light) -> Light {
        if let Some(d) = self.direction {
            light.direction = d;
        }
        if let Some(s) = self.strength {
            light.direction = light.unit_direction() * s.max(0.0);
        }
        if let Some(c) = self.ambient {
            light.ambient = c.max(0.0);
        }
        if let Some(c) = self.color {
            light.color = unit_luminance(c);
        }
        if let Some(c) = self.ambient_color {
            light.ambient_color = unit_luminance(c);
        }
        light
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Normals of a hemisphere seen from the front plus a floor and walls.
    fn test_normals(w: usize, h: usize) -> Normals {
        let mut n = Normals::filled(w, h, Vec3::Z);
        for y in 0..h {
            for x in 0..w {
                let u = (x as f32 + 0.5) / w as f32 * 2.0 - 1.0;
                let v = 1.0 - (y as f32 + 0.5) / h as f32 * 2.0;
                let r2 = u * u + v * v;
                let nn = if r2 < 0.8 {
                    Vec3::new(u, v, (1.0 - r2).sqrt())
                } else if v < -0.6 {
                    Vec3::new(0.0, 1.0, 0.2).normalize()
                } else {
                    Vec3::new(-u.signum() * 0.7, 0.0, 0.7).normalize()
                };
                n.set(x, y, nn.normalize());
            }
        }
        n
    }

    fn render(n: &Normals, l: Vec3, c: f32) -> Plane {
        n.map(|nn| nn.dot(l) + c)
    }

    #[test]
    fn recovers_known_light_exactly() {
        let n = test_normals(64, 48);
        let l = Vec3::new(-0.4, 0.5, 0.6);
        let s = render(&n, l, 0.15);
        let w = Plane::filled(64, 48, 1.0);
        let fit = fit_light(&s, &n, &w).unwrap();
        assert!((fit.light.direction - l).length() < 1e-4, "{:?}", fit.light);
        assert!((fit.light.ambient - 0.15).abs() < 1e-4);
        assert!(fit.rms < 1e-4);
        assert_eq!(fit.valid_pixels, 64 * 48);
    }

    #[test]
    fn a_new_direction_keeps_the_level_and_gets_its_residual() {
        let n = test_normals(64, 48);
        let l = Vec3::new(0.6, 0.5, 0.3);
        // The clamped Lambertian the app renders, plus ambient.
        let s = n.map(|nn| nn.dot(l).max(0.0) + 0.2);
        let w = Plane::filled(64, 48, 1.0);
        let fit = fit_light(&s, &n, &w).unwrap();
        let right = with_direction(fit, l * 7.0, &s, &n, &w).unwrap();
        assert!((right.light.unit_direction() - l.normalize()).length() < 1e-5);
        assert!((right.light.strength() - fit.light.strength()).abs() < 1e-5);
        assert_eq!(right.light.ambient, fit.light.ambient);
        assert_eq!(right.valid_pixels, fit.valid_pixels);
        // The residual is the new light's: the true direction at the true
        // level explains the shading exactly, another direction does not.
        let exact = Light::new(l, l.length(), 0.2);
        let exact_fit = LightFit {
            light: exact,
            ..fit
        };
        assert!(with_direction(exact_fit, l, &s, &n, &w).unwrap().rms < 1e-5);
        let wrong = with_direction(exact_fit, -l, &s, &n, &w).unwrap();
        assert!(wrong.rms > 0.1, "{}", wrong.rms);
        // A zero strength keeps the direction.
        let dark = LightFit {
            light: Light::new(l, 0.0, 0.3),
            ..fit
        };
        let kept = with_direction(dark, Vec3::X, &s, &n, &w).unwrap();
        assert!((kept.light.unit_direction() - Vec3::X).length() < 1e-5);
        // A light from behind comes into the outward hemisphere (z >= 0)
        // with its side and height; straight from behind it faces the camera.
        let behind = with_direction(fit, Vec3::new(0.5, 0.78, -0.38), &s, &n, &w).unwrap();
        let d = behind.light.unit_direction();
        assert!(d.z == 0.0 && d.x > 0.5 && d.y > 0.8, "{d}");
        let back = with_direction(fit, -Vec3::Z, &s, &n, &w).unwrap();
        assert_eq!(back.light.unit_direction(), Vec3::Z);
        assert!(with_direction(fit, Vec3::ZERO, &s, &n, &w).is_err());
        assert!(with_direction(fit, Vec3::NAN, &s, &n, &w).is_err());
        let none = Plane::filled(64, 48, 0.0);
        assert!(with_direction(fit, l, &s, &n, &none).is_err());
    }

    #[test]
    fn bounds_hold_for_back_light_and_negative_ambient() {
        let n = test_normals(40, 30);
        let w = Plane::filled(40, 30, 1.0);
        // Light from behind: unconstrained l_z would be negative.
        let fit = fit_light(&render(&n, Vec3::new(0.2, 0.1, -0.8), 0.9), &n, &w).unwrap();
        assert!(fit.light.direction.z >= 0.0 && fit.light.ambient >= 0.0);
        // Shading that wants a negative ambient.
        let fit = fit_light(&render(&n, Vec3::new(0.0, 0.0, 1.0), -0.5), &n, &w).unwrap();
        assert!(fit.light.ambient >= 0.0 && fit.light.direction.z >= 0.0);
    }

    #[test]
    fn too_few_pixels_is_an_error() {
        let n = test_normals(8, 8);
        let s = render(&n, Vec3::Z, 0.1);
        let w = Plane::filled(8, 8, 0.0);
        assert!(fit_light(&s, &n, &w).is_err());
    }

    #[test]
    fn degenerate_normals_do_not_fail() {
        let n = Normals::filled(10, 10, Vec3::Z);
        let s = Plane::filled(10, 10, 0.7);
        let fit = fit_light(&s, &n, &Plane::filled(10, 10, 1.0)).unwrap();
        assert!((fit.light.direction.z + fit.light.ambient - 0.7).abs() < 1e-3);
        assert!(fit.light.direction.is_finite());
    }

    #[test]
    fn underdetermined_fit_is_repeatable_and_takes_the_neutral_split() {
        // Wall (0,0,1) above a floor tilted 30 degrees: horizontal light and
        // the frontal/ambient split are not determined by the data.
        let (w, h) = (200, 150);
        let floor = Vec3::new(0.0, 0.5, 0.866).normalize();
        let n = Normals::from_vec(
            w,
            h,
            (0..w * h)
                .map(|i| if i / w < 90 { Vec3::Z } else { floor })
                .collect(),
        )
        .unwrap();
        let s = n.map(|nn| if nn == Vec3::Z { 0.5 } else { 0.8 });
        let wts = Plane::filled(w, h, 1.0);
        let a = fit_light(&s, &n, &wts).unwrap();
        for _ in 0..5 {
            assert_eq!(fit_light(&s, &n, &wts).unwrap().light, a.light);
        }
        assert!(a.rms < 1e-3, "the data is still fitted: rms {}", a.rms);
        assert!(
            a.light.ambient > 0.05 && a.light.direction.x.abs() < 1e-3,
            "{:?}",
            a.light
        );
    }

    #[test]
    fn valid_pixel_rule() {
        let img = Rgb::from_vec(4, 1, vec![[0.01; 3], [0.5; 3], [0.99; 3], [0.5; 3]]).unwrap();
        let ex = Plane::from_vec(4, 1, vec![0.0, 0.0, 0.0, 0.3]).unwrap();
        assert_eq!(valid_pixels(&img, Some(&ex)).data, vec![0.0, 1.0, 0.0, 0.0]);
    }

    proptest! {
        #[test]
        fn recovers_any_feasible_light(lx in -1.0f32..1.0, ly in -1.0f32..1.0, lz in 0.0f32..1.0, c in 0.0f32..0.6) {
            let n = test_normals(32, 24);
            let l = Vec3::new(lx, ly, lz);
            let fit = fit_light(&render(&n, l, c), &n, &Plane::filled(32, 24, 1.0)).unwrap();
            prop_assert!((fit.light.direction - l).length() < 1e-3);
            prop_assert!((fit.light.ambient - c).abs() < 1e-3);
        }

        #[test]
        fn always_within_bounds(lx in -2.0f32..2.0, ly in -2.0f32..2.0, lz in -2.0f32..2.0, c in -1.0f32..1.0, noise in 0.0f32..0.3) {
            let n = test_normals(24, 18);
            let mut s = render(&n, Vec3::new(lx, ly, lz), c);
            for (i, v) in s.data.iter_mut().enumerate() {
                *v += noise * (((i * 7919) % 13) as f32 / 13.0 - 0.5);
            }
            let fit = fit_light(&s, &n, &Plane::filled(24, 18, 1.0)).unwrap();
            prop_assert!(fit.light.direction.z >= 0.0);
            prop_assert!(fit.light.ambient >= 0.0);
            prop_assert!(fit.light.direction.is_finite() && fit.rms.is_finite());
        }
    }

    #[test]
    fn light_colors_come_back_from_coloured_shading() {
        // A sphere-like spread of normals under a warm sun and a blue sky.
        let (w, h) = (40, 30);
        let light = Light::new(Vec3::new(0.5, 0.6, 0.6), 0.9, 0.3);
        let (sun, sky) = ([1.3, 0.95, 0.6], [0.7, 1.0, 1.5]);
        let mut normals = Normals::filled(w, h, Vec3::Z);
        let mut lum = Plane::filled(w, h, 0.0);
        let mut tint_img = Rgb::filled(w, h, [1.0; 3]);
        for y in 0..h {
            for x in 0..w {
                let n = Vec3::new(x as f32 / w as f32 - 0.5, y as f32 / h as f32 - 0.5, 0.7)
                    .normalize();
                let d = n.dot(light.direction).max(0.0);
                let rgb: [f32; 3] = [0, 1, 2].map(|k| sun[k] * d + sky[k] * light.ambient);
                let l = crate::color::luminance(rgb);
                let i = y * w + x;
                normals.data[i] = n;
                lum.data[i] = l;
                tint_img.data[i] = rgb.map(|v| v / l);
            }
        }
        let weight = Plane::filled(w, h, 1.0);
        let c = fit_light_colors(&lum, &tint_img, &normals, &weight, &light);
        let unit = |v: [f32; 3]| v.map(|x| x / crate::color::luminance(v));
        let (es, ek) = (unit(sun), unit(sky));
        for k in 0..3 {
            assert!(
                (c.direct[k] - es[k]).abs() < 0.08,
                "{:?} vs {es:?}",
                c.direct
            );
            assert!(
                (c.ambient[k] - ek[k]).abs() < 0.08,
                "{:?} vs {ek:?}",
                c.ambient
            );
        }
        // Grey shading gives white; mismatched sizes give white.
        let grey = Rgb::filled(w, h, [1.0; 3]);
        let g = fit_light_colors(&lum, &grey, &normals, &weight, &light);
        assert!(g
            .direct
            .iter()
            .chain(&g.ambient)
            .all(|v| (v - 1.0).abs() < 1e-4));
        let small = Rgb::filled(2, 2, [1.0; 3]);
        assert_eq!(
            fit_light_colors(&lum, &small, &normals, &weight, &light),
            LightColors::default()
        );
    }

    #[test]
    fn two_coloured_regions_lit_alike_do_not_split_into_neon_colours() {
        // A blue-green wall and an orange floor that the light reaches
        // about equally (n . l 0.93 and 0.83): which term is which colour
        // is barely observable, so both stay near the mean colour.
        let (w, h) = (40, 30);
        let light = Light::new(Vec3::new(-0.08, 0.36, 0.93), 0.9, 0.6);
        let floor = Vec3::new(0.0, 0.82, 0.57).normalize();
        let mut normals = Normals::filled(w, h, Vec3::Z);
        let mut tint_img = Rgb::filled(w, h, [0.8, 1.05, 1.1]);
        for i in w * h / 2..w * h {
            normals.data[i] = floor;
            tint_img.data[i] = [1.5, 0.85, 0.5];
        }
        let lum = Plane {
            width: w,
            height: h,
            data: normals
                .data
                .iter()
                .map(|n| n.dot(light.direction).max(0.0) + light.ambient)
                .collect(),
        };
        let c = fit_light_colors(&lum, &tint_img, &normals, &Plane::filled(w, h, 1.0), &light);
        for col in [c.direct, c.ambient] {
            assert!(col.iter().all(|&v| (0.5..=1.6).contains(&v)), "{c:?}");
        }
    }

    #[test]
    fn fitted_colors_are_bounded_and_of_unit_luminance() {
        let n = Normals::filled(8, 8, Vec3::Z);
        let lum = Plane::filled(8, 8, 1.0);
        let neon = Rgb::filled(8, 8, [0.0, 1.39, 0.0]);
        let c = fit_light_colors(
            &lum,
            &neon,
            &n,
            &Plane::filled(8, 8, 1.0),
            &Light::default(),
        );
        for col in [c.direct, c.ambient] {
            assert!((crate::color::luminance(col) - 1.0).abs() < 1e-4);
            // Bounded, then renormalised: near the bound, not past it by much.
            assert!(
                col.iter().all(|&v| (0.25..=MAX_COLOR_GAIN).contains(&v)),
                "{col:?}"
            );
        }
    }

    #[test]
    fn tint_mixes_the_two_colours_by_share() {
        let cols = LightColors {
            direct: [1.0, 0.5, 0.0],
            ambient: [0.0, 0.5, 1.0],
        };
        assert_eq!(tint(cols, 1.0, 0.0), [1.0, 0.5, 0.0]);
        assert_eq!(tint(cols, 0.0, 1.0), [0.0, 0.5, 1.0]);
        assert_eq!(tint(cols, 0.0, 0.0), WHITE);
        assert_eq!(Light::default().tint_at(Vec3::Z), WHITE);
    }

    #[test]
    fn light_records_parse_and_bad_ones_are_errors() {
        let l = Light::default().with_colors(LightColors {
            direct: [1.2, 0.95, 0.7],
            ambient: [0.8, 1.0, 1.3],
        });
        let text = serde_json::to_string(&l.to_json()).unwrap();
        let back = LightJson::parse(&text).unwrap();
        assert!((back.direction - l.direction).length() < 1e-5);
        assert!((back.ambient - l.ambient).abs() < 1e-6);
        for bad in [
            "",
            "{}",
            r#"{"direction":[0,0,0],"strength":1,"ambient":0.2}"#,
            r#"{"direction":[0,1,0],"strength":-1,"ambient":0.2}"#,
            r#"{"direction":[0,1,0],"strength":1,"ambient":0.2,"color":[0,0,0]}"#,
            r#"{"direction":[0,1,0],"strength":1,"ambient":0.2,"color":[1,-1,1]}"#,
            r#"{"direction":[0,1e39,0],"strength":1,"ambient":0.2}"#,
        ] {
            assert!(LightJson::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn light_json_without_colours_reads_as_white_and_colours_round_trip() {
        let j: LightJson =
            serde_json::from_str(r#"{"direction":[0,1,0],"strength":1,"ambient":0.2}"#).unwrap();
        assert_eq!((j.color, j.ambient_color), (WHITE, WHITE));
        let l = Light::default().with_colors(LightColors {
            direct: [1.2, 0.9, 0.7],
            ambient: [0.8, 1.0, 1.3],
        });
        let back: LightJson =
            serde_json::from_str(&serde_json::to_string(&l.to_json()).unwrap()).unwrap();
        assert_eq!(back.color, [1.2, 0.9, 0.7]);
        assert_eq!(back.ambient_color, [0.8, 1.0, 1.3]);
    }

    #[test]
    fn light_scale_matches_the_surroundings() {
        let (w, h) = (40, 30);
        let light = Light::new(Vec3::new(0.0, 0.5, 1.0), 0.6, 0.2);
        let normals = Normals::filled(w, h, Vec3::Z);
        let predicted = Vec3::Z.dot(light.direction) + light.ambient;
        let shading = Plane::filled(w, h, 2.0 * predicted);
        let valid = Plane::filled(w, h, 1.0);
        let scaled = match_light_scale(&light, &normals, &shading, &valid);
        assert!((scaled.strength() - 2.0 * light.strength()).abs() < 1e-4);
        assert!((scaled.ambient - 2.0 * light.ambient).abs() < 1e-5);
        // Nothing valid: unchanged.
        let none = Plane::filled(w, h, 0.0);
        assert_eq!(match_light_scale(&light, &normals, &shading, &none), light);
    }

    #[test]
    fn override_replaces_parts() {
        let est = Light::new(Vec3::new(1.0, 0.0, 1.0), 2.0, 0.3);
        let o = LightOverride {
            direction: None,
            strength: Some(0.5),
            ambient: Some(0.1),
            ..Default::default()
        };
        let l = o.apply(est);
        assert!((l.strength() - 0.5).abs() < 1e-6);
        assert!((l.unit_direction() - est.unit_direction()).length() < 1e-6);
        assert_eq!(l.ambient, 0.1);
        let o = LightOverride {
            direction: Some(Vec3::new(0.0, 0.0, 0.7)),
            ..Default::default()
        };
        assert_eq!(o.apply(est).direction, Vec3::new(0.0, 0.0, 0.7));
        assert_eq!(LightOverride::default().apply(est), est);
        assert_eq!(
            o.origin(),
            LightOrigin::Set,
            "any override is the user's light"
        );
        let ambient_only = LightOverride {
            ambient: Some(0.3),
            ..Default::default()
        };
        assert_eq!(ambient_only.origin(), LightOrigin::Set);
        assert_eq!(LightOverride::default().origin(), LightOrigin::Estimated);
        // Colours are scaled to unit luminance and leave the origin estimated.
        let warm = LightOverride {
            color: Some([2.0, 1.0, 0.5]),
            ambient_color: Some([0.0, 0.0, 0.0]),
            ..Default::default()
        };
        let l = warm.apply(est);
        assert!((crate::color::luminance(l.color) - 1.0).abs() < 1e-5);
        assert!(l.color[0] > l.color[1] && l.color[1] > l.color[2]);
        assert_eq!(l.ambient_color, WHITE, "black is no colour: white");
        assert_eq!(l.direction, est.direction);
        assert_eq!(warm.origin(), LightOrigin::Estimated);
    }
}
