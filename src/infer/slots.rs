//! The six model slots and their I/O contracts, checked against what a
//! model declares when it is loaded.
//!
//! Common rules: NCHW `float32`, batch 1; input tensor 0 is the image, output
//! tensor 0 the result (other outputs are ignored); H and W may be dynamic
//! (run at the slot's working size, padded by edge replication to the slot's
//! multiple, 32 by default) or fixed (the input is resized to them and the
//! result resized back). Per slot (channel order in brackets):
//!
//! | slot | input 0 | output 0 |
//! |---|---|---|
//! | `intrinsic` | `[1,3,H,W]` RGB in \[0,1\], sRGB-encoded or linear (`input`) | `[1,1,H,W]` inverse shading `1/(1+S)` (the Careaga-Aksoy intrinsic nets' encoding), `[1,3,H,W]` linear albedo, or `[1,4,H,W]` RGB shading (`1/(1+L)` of its luminance, then its unit-luminance colour) |
//! | `normals` | `[1,3,H,W]` RGB in \[0,1\] (`input`, `normalize`), or `[1,4,H,W]`: the same plus the object's soft mask (all 0 for a whole scene; the built-in model) | `[1,3,H,W]` normals in the declared `convention` and `range` |
//! | `depth` | `[1,3,H,W]` RGB in \[0,1\] (`input`, `normalize`) | `[1,1,H,W]` or `[1,H,W]` relative disparity (larger = closer) or depth (`output`) |
//! | `albedo` | `[1,4,H,W]`: composite albedo linear RGB + object mask | `[1,6]`: exposure (stops), white-balance gains r, g, b, saturation, tone-curve exponent |
//! | `light` | `[1,4,H,W]`: the background, sRGB RGB in \[0,1\], plus a plane of zeros (the shipped model), or `[1,3,H,W]` RGB | `[1,3]`: the direction toward the light, camera space, any length |
//! | `reshade` | `[1,9,H,W]`, [`crate::reshade::INPUT_CHANNELS`] encoded by [`crate::reshade::encode_input`] (the paper's), or `[1,10,H,W]`: the same plus [`crate::reshade::LIGHT_SET_CHANNEL`] (the shipped model) | `[1,1,H,W]` inverse shading `1/(1+S)` |

use std::str::FromStr;

use super::session::{Model, TensorInfo};
use crate::error::{Error, Result};

/// A pluggable stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Slot {
    /// Intrinsic decomposition (albedo, shading).
    Intrinsic,
    /// Camera-space surface normals.
    Normals,
    /// Relative depth.
    Depth,
    /// Albedo harmonization (edit parameters).
    Albedo,
    /// The background's light direction.
    Light,
    /// Re-shading (refined shading from the paper's nine channels).
    Reshade,
}

impl Slot {
    /// Every slot, in pipeline order.
    pub const ALL: [Slot; 6] = [
        Slot::Intrinsic,
        Slot::Normals,
        Slot::Depth,
        Slot::Albedo,
        Slot::Light,
        Slot::Reshade,
    ];

    /// The slot's position in [`Slot::ALL`].
    #[must_use]
    pub fn index(self) -> usize {
        self as usize
    }

    /// The slot's name in `--model SLOT=PATH` and `[models.SLOT]`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Slot::Intrinsic => "intrinsic",
            Slot::Normals => "normals",
            Slot::Depth => "depth",
            Slot::Albedo => "albedo",
            Slot::Light => "light",
            Slot::Reshade => "reshade",
        }
    }

    /// Input channel counts the contract accepts, the first the default
    /// for a model that leaves the count dynamic.
    #[must_use]
    pub fn input_channels(self) -> &'static [i64] {
        match self {
            Slot::Intrinsic => &[3],
            // RGB, or RGB + the object's mask (0 for a whole scene: the built-ins).
            Slot::Normals | Slot::Depth => &[3, 4],
            Slot::Albedo => &[4],
            // RGB + zeros (the normals net's scene input: the built-in), or RGB.
            Slot::Light => &[4, 3],
            // The paper's nine, or nine + light_set (crate::reshade::LIGHT_SET_CHANNEL).
            Slot::Reshade => &[9, 10],
        }
    }

    /// Output channel counts the contract accepts (for `albedo`: vector length).
    #[must_use]
    pub fn output_channels(self) -> &'static [i64] {
        match self {
            Slot::Intrinsic => &[1, 3, 4],
            Slot::Normals => &[3],
            Slot::Depth | Slot::Reshade => &[1],
            Slot::Albedo => &[6],
            Slot::Light => &[3],
        }
    }

    /// The default multiple H and W are padded to.
    #[must_use]
    pub fn default_multiple(self) -> usize {
        32
    }

    /// The default working long side, in pixels, the model runs at.
    ///
    /// The re-shader's 256: the shipped model was trained on ~180 px crops
    /// around objects of ~100 px (`training/`), and the app's crop (object
    /// plus half its size on each side) at 256 px puts the object at ~128 px,
    /// the scale it learned; it also keeps a forward near 20 ms on two cores.
    /// The refinement comes back as a ratio on the full-resolution Lambertian,
    /// so its detail is kept. A plugged model trained at another scale sets
    /// `size` in its slot.
    #[must_use]
    pub fn default_size(self) -> usize {
        match self {
            Slot::Intrinsic | Slot::Normals => 768,
            Slot::Depth => 518,
            Slot::Albedo => 256,
            // The shipped light model learned backgrounds at 128-224 px.
            Slot::Light => 192,
            Slot::Reshade => 256,
        }
    }

    /// The contract in one line, for error messages and `relight models`.
    #[must_use]
    pub fn contract(self) -> &'static str {
        match self {
            Slot::Intrinsic => {
                "input 0 float32 [1, 3, H, W] RGB in [0,1]; output 0 float32 [1, 1, H, W] inverse shading 1/(1+S), [1, 3, H, W] linear albedo, or [1, 4, H, W] RGB shading (1/(1+L) of its luminance, then its colour of unit luminance)"
            }
            Slot::Normals => {
                "input 0 float32 [1, 3, H, W] RGB in [0,1], or [1, 4, H, W] RGB + object mask (0 for a scene); output 0 float32 [1, 3, H, W] normals (convention and range as configured)"
            }
            Slot::Depth => {
                "input 0 float32 [1, 3, H, W] RGB in [0,1], or [1, 4, H, W] RGB + object mask (0 for a scene); output 0 float32 [1, 1, H, W] or [1, H, W] relative disparity (larger = closer) or depth"
            }
            Slot::Albedo => {
                "input 0 float32 [1, 4, H, W] (albedo r, g, b linear, mask); output 0 float32 [1, 6] (exposure stops, wb r, wb g, wb b, saturation, curve)"
            }
            Slot::Light => {
                "input 0 float32 [1, 4, H, W] (background r, g, b sRGB in [0,1], zeros) or [1, 3, H, W]; output 0 float32 [1, 3] (direction toward the light, camera space: x right, y up, z toward the viewer)"
            }
            Slot::Reshade => {
                "input 0 float32 [1, 9, H, W] (mask, r, g, b, inv_shading, nx, ny, nz, depth) or [1, 10, H, W] (the same + light_set: 1 = light set by the user, 0 = estimated); output 0 float32 [1, 1, H, W] inverse shading 1/(1+S); H, W multiples of 32"
            }
        }
    }
}

impl std::fmt::Display for Slot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Slot {
    type Err = String;

    /// Slot names, with the aliases `albedo-harmonizer`, `harmonizer` and `reshader`.
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "intrinsic" => Ok(Slot::Intrinsic),
            "normals" | "normal" => Ok(Slot::Normals),
            "depth" => Ok(Slot::Depth),
            "albedo" | "albedo-harmonizer" | "albedo_harmonizer" | "harmonizer" => Ok(Slot::Albedo),
            "light" => Ok(Slot::Light),
            "reshade" | "reshader" | "reshading" => Ok(Slot::Reshade),
            other => Err(format!(
                "unknown model slot '{other}' (expected intrinsic, normals, depth, albedo, light or reshade)"
            )),
        }
    }
}

fn dim_ok(declared: i64, wanted: &[i64]) -> bool {
    declared < 0 || wanted.contains(&declared)
}

/// What is wrong with `model` for `slot`, or `None` when it fits the contract.
#[must_use]
pub fn violation(slot: Slot, model: &Model) -> Option<String> {
    check(slot, model.inputs(), model.outputs())
}

/// Checks declared inputs and outputs against `slot`'s contract.
fn check(slot: Slot, inputs: &[TensorInfo], outputs: &[TensorInfo]) -> Option<String> {
    let Some(input) = inputs.first() else {
        return Some("declares no input".into());
    };
    if inputs.len() > 1 {
        return Some(format!(
            "declares {} inputs ({}) but the contract has exactly one",
            inputs.len(),
            inputs
                .iter()
                .map(|i| i.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let accepted = slot.input_channels();
    if !input.is_f32()
        || input.shape.len() != 4
        || !dim_ok(input.shape[0], &[1])
        || !dim_ok(input.shape[1], accepted)
    {
        let c = accepted
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
            .join(" or ");
        return Some(format!(
            "input 0 is {} {} but the contract expects float32 [1, {c}, H, W]",
            input.element,
            input.dims_text()
        ));
    }
    let Some(output) = outputs.first() else {
        return Some("declares no output".into());
    };
    let wanted = slot.output_channels();
    let fits = output.is_f32()
        && match (slot, output.shape.len()) {
            (Slot::Albedo | Slot::Light, 2) => {
                dim_ok(output.shape[0], &[1]) && dim_ok(output.shape[1], wanted)
            }
            (Slot::Albedo | Slot::Light, 1) => dim_ok(output.shape[0], wanted),
            (Slot::Albedo | Slot::Light, _) => false,
            (_, 4) => dim_ok(output.shape[0], &[1]) && dim_ok(output.shape[1], wanted),
            (Slot::Depth, 3) => dim_ok(output.shape[0], &[1]),
            _ => false,
        };
    if fits {
        None
    } else {
        let expect = match slot {
            Slot::Albedo => "float32 [1, 6]".to_string(),
            Slot::Light => "float32 [1, 3]".to_string(),
            Slot::Depth => "float32 [1, 1, H, W] or [1, H, W]".to_string(),
            _ => format!(
                "float32 [1, {}, H, W]",
                wanted
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join(" or ")
            ),
        };
        Some(format!(
            "output 0 is {} {} but the contract expects {expect}",
            output.element,
            output.dims_text()
        ))
    }
}

/// [`violation`] as an error naming the model file and the whole contract.
pub fn validate(slot: Slot, model: &Model) -> Result<()> {
    match violation(slot, model) {
        None => Ok(()),
        Some(v) => Err(Error::Model {
            path: model.source().to_owned(),
            reason: format!(
                "does not fit the {slot} slot: {v} (contract: {})",
                slot.contract()
            ),
        }),
    }
}

/// The number of input channels `model` is run with for `slot`: its declared
/// count when static (already checked against the contract), else the
/// contract's first.
#[must_use]
pub fn input_channels(slot: Slot, model: &Model) -> usize {
    match model.inputs().first().and_then(|i| i.shape.get(1)) {
        Some(&c) if c > 0 => c as usize,
        _ => slot.input_channels()[0] as usize,
    }
}

/// Declared fixed `(height, width)` of input 0, when both are static.
#[must_use]
pub fn fixed_size(model: &Model) -> Option<(usize, usize)> {
    let s = &model.inputs().first()?.shape;
    match (s.get(2), s.get(3)) {
        (Some(&h), Some(&w)) if h > 0 && w > 0 => Some((h as usize, w as usize)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(shape: &[i64]) -> TensorInfo {
        TensorInfo {
            name: "x".into(),
            element: "float32".into(),
            shape: shape.to_vec(),
        }
    }

    #[test]
    fn names_round_trip() {
        for s in Slot::ALL {
            assert_eq!(s.name().parse::<Slot>(), Ok(s));
        }
        for (i, s) in Slot::ALL.iter().enumerate() {
            assert_eq!(s.index(), i);
        }
        assert_eq!("reshader".parse::<Slot>(), Ok(Slot::Reshade));
        assert_eq!("albedo-harmonizer".parse::<Slot>(), Ok(Slot::Albedo));
        assert!("shading".parse::<Slot>().is_err());
    }

    #[test]
    fn contract_checks() {
        assert_eq!(
            check(Slot::Reshade, &[t(&[1, 9, -1, -1])], &[t(&[1, 1, -1, -1])]),
            None
        );
        assert_eq!(
            check(Slot::Reshade, &[t(&[1, 10, -1, -1])], &[t(&[1, 1, -1, -1])]),
            None,
            "nine + light_set"
        );
        let v = check(Slot::Reshade, &[t(&[1, 3, -1, -1])], &[t(&[1, 1, -1, -1])]).unwrap();
        assert!(
            v.contains("[1, 3, ?, ?]") && v.contains("[1, 9 or 10, H, W]"),
            "{v}"
        );
        assert!(check(Slot::Reshade, &[t(&[1, 11, -1, -1])], &[t(&[1, 1, -1, -1])]).is_some());
        assert!(check(Slot::Reshade, &[t(&[1, 9, -1, -1])], &[t(&[1, 3, -1, -1])]).is_some());
        assert_eq!(
            check(Slot::Depth, &[t(&[1, 3, 518, 518])], &[t(&[1, 518, 518])]),
            None
        );
        assert_eq!(
            check(Slot::Albedo, &[t(&[1, 4, -1, -1])], &[t(&[1, 6])]),
            None
        );
        assert!(check(Slot::Albedo, &[t(&[1, 4, -1, -1])], &[t(&[1, 5])]).is_some());
        assert_eq!(
            check(Slot::Light, &[t(&[1, 4, -1, -1])], &[t(&[1, 3])]),
            None
        );
        assert_eq!(
            check(Slot::Light, &[t(&[1, 3, 192, 192])], &[t(&[3])]),
            None
        );
        let v = check(Slot::Light, &[t(&[1, 4, -1, -1])], &[t(&[1, 3, -1, -1])]).unwrap();
        assert!(v.contains("[1, 3]"), "{v}");
        assert!(check(Slot::Light, &[t(&[1, 5, -1, -1])], &[t(&[1, 3])]).is_some());
        assert_eq!(
            check(
                Slot::Intrinsic,
                &[t(&[-1, 3, -1, -1])],
                &[t(&[1, 3, -1, -1])]
            ),
            None
        );
        let mut i64_in = t(&[1, 3, -1, -1]);
        i64_in.element = "int64".into();
        assert!(check(Slot::Normals, &[i64_in], &[t(&[1, 3, -1, -1])]).is_some());
        assert!(check(
            Slot::Normals,
            &[t(&[1, 3, -1, -1]), t(&[1])],
            &[t(&[1, 3, -1, -1])]
        )
        .is_some());
    }
}
