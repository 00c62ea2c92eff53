//! Models compiled into the binary (DESIGN §3: the shipped networks live in
//! `assets/models/` and work offline): the re-shader and the intrinsic,
//! normals, depth and light networks.
//!
//! The project's re-shading model is trained in `training/` and exported to
//! `assets/models/reshade.onnx`; it is embedded here, checked against the
//! `reshade` contract when loaded, and run at the slot's working size.
//! It is the default re-shader ([`RESHADE_BY_DEFAULT`]); `--reshade none`
//! (or `--model reshade=none`, `path = "none"`) turns it off.

/// The embedded `assets/models/reshade.onnx`.
pub const RESHADE_ONNX: Option<&[u8]> = Some(include_bytes!("../../assets/models/reshade.onnx"));

/// Whether the embedded network is the default re-shader. Yes since the
/// third model: on the held-out test renders it brings the shading MSE to
/// 59.8% of the Lambertian input's (target <= 60%) and moves the objects'
/// shading level on the shared real photos by a median factor of 0.83
/// (assets/models/MODEL_CARD.md, training/real_check.py).
pub const RESHADE_BY_DEFAULT: bool = true;

/// How the embedded re-shading model is named in messages and `relight models`.
pub const RESHADE_NAME: &str = "built-in assets/models/reshade.onnx";

/// The embedded `assets/models/normals.onnx`: scene and object normals
/// (RGB + object mask in, camera-space normals out), trained in `training/`
/// (`layers_train.py`; model card `assets/models/NORMALS_MODEL_CARD.md`).
/// It is the default of the `normals` slot; `--model normals=classical`
/// selects the classical inflation / layout prior, which also stays the
/// fallback when the network cannot run.
pub const NORMALS_ONNX: Option<&[u8]> = Some(include_bytes!("../../assets/models/normals.onnx"));

/// How the embedded normals model is named in messages and `relight models`.
pub const NORMALS_NAME: &str = "built-in assets/models/normals.onnx";

/// The embedded normals model's working long side: it learned whole scenes
/// at 224-320 px and object crops at 128-224 px (`training/layers_train.py`).
pub const NORMALS_SIZE: usize = 256;

/// The embedded `assets/models/intrinsic.onnx`: albedo and RGB shading
/// (sRGB in; inverse shading luminance and the shading's colour out),
/// trained in `training/` (`intrinsic_train.py`; model card
/// `assets/models/INTRINSIC_MODEL_CARD.md`). It is the default of the
/// `intrinsic` slot; `--model intrinsic=classical` selects the classical
/// colour Retinex (white light), which also stays the fallback.
pub const INTRINSIC_ONNX: Option<&[u8]> =
    Some(include_bytes!("../../assets/models/intrinsic.onnx"));

/// How the embedded intrinsic model is named in messages and `relight models`.
pub const INTRINSIC_NAME: &str = "built-in assets/models/intrinsic.onnx";

/// The embedded intrinsic model's working long side: it learned whole
/// scenes at 224-320 px and object crops at 128-224 px. Its shading is
/// upsampled to the pipeline's working size; the albedo then keeps every
/// detail of the image (albedo = image / shading).
pub const INTRINSIC_SIZE: usize = 320;

/// The embedded `assets/models/depth.onnx`: relative depth (RGB + object
/// mask in, disparity up to scale and shift out), trained in `training/`
/// (`layers_train.py --net depth`; model card
/// `assets/models/DEPTH_MODEL_CARD.md`). It is the default of the `depth`
/// slot; `--model depth=classical` selects the depth integrated from the
/// normals, which also stays the fallback when the network cannot run.
pub const DEPTH_ONNX: Option<&[u8]> = Some(include_bytes!("../../assets/models/depth.onnx"));

/// How the embedded depth model is named in messages and `relight models`.
pub const DEPTH_NAME: &str = "built-in assets/models/depth.onnx";

/// The embedded depth model's working long side: the normals net's scales
/// (whole scenes at 224-320 px, object crops at 128-224 px).
pub const DEPTH_SIZE: usize = 256;

/// The embedded `assets/models/light.onnx`: the direction toward a
/// background's light (sRGB + a zero plane in, a camera-space direction
/// out), trained in `training/` (`light_train.py` on `render/lights.py`
/// rooms with props, distant lights and lamps; model card
/// `assets/models/LIGHT_MODEL_CARD.md`). The `light` slot's default
/// ([`LIGHT_BY_DEFAULT`]); `--model light=classical` selects the
/// least-squares fit alone, which also stays the fallback.
pub const LIGHT_ONNX: Option<&[u8]> = Some(include_bytes!("../../assets/models/light.onnx"));

/// Whether the embedded light network is the `light` slot's default. Yes
/// since it learned lamps in the room (stop 26): on held-out renders the
/// direction error is 24.6° with props and 18.5° with lamps (test;
/// classical 46.3° and 51.6°), and on the shared photos it finds the sun's
/// side on `cone_org.jpeg` and the window's on `classroom.jpeg`, where the
/// classical prior's x is always 0. On backgrounds with nothing that casts
/// a shadow it is about 3° worse than the prior (44.6° vs 41.6°). Its
/// first failure, the demo room "lit from the right", was the demo's own
/// floor (its left half drawn at 45% brightness). `--model light=classical`
/// (or `[models.light] path = "classical"`) turns it off.
pub const LIGHT_BY_DEFAULT: bool = true;

/// Whether `slot` with no model configured runs its shipped network (when
/// one ships) rather than the classical stage: [`RESHADE_BY_DEFAULT`],
/// [`LIGHT_BY_DEFAULT`], yes for the others.
#[must_use]
pub fn on_by_default(slot: super::slots::Slot) -> bool {
    use super::slots::Slot;
    match slot {
        Slot::Reshade => RESHADE_BY_DEFAULT,
        Slot::Light => LIGHT_BY_DEFAULT,
        Slot::Intrinsic | Slot::Normals | Slot::Depth | Slot::Albedo => true,
    }
}

/// How the embedded light model is named in messages and `relight models`.
pub const LIGHT_NAME: &str = "built-in assets/models/light.onnx";

/// The embedded light model's working long side: it learned backgrounds at
/// 128-224 px (`training/light_train.py`).
pub const LIGHT_SIZE: usize = 192;
