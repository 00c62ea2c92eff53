//! The controls panel: light (sphere, strength, ambient, colours, reset to
//! estimate), object placement, albedo harmonization, re-shading switch.

use eframe::egui::{self, Slider};
use glam::Vec3;

use crate::harmonize::{AlbedoEdit, AlbedoParts};

use super::commands::Command;
use super::edit::{AlbedoControls, Edit, LightEdit};
use super::light_sphere::light_sphere_ui;

/// What the panel shows besides the edit.
pub struct ControlsInfo {
    /// The estimated light (white), when an object is analysed.
    pub estimate: Option<LightEdit>,
    /// Display brightness of shading.
    pub shading_gain: f32,
    /// The automatic albedo estimate, when computed.
    pub albedo_estimate: Option<AlbedoEdit>,
    /// The parts of the estimate that apply when the user has not picked
    /// them (the harmonizer's default for the object's layers).
    pub albedo_default_parts: AlbedoParts,
    /// Whether an object is loaded (placement and albedo controls enabled).
    pub has_object: bool,
    /// Name of the re-shading stage.
    pub reshader: String,
    /// Whether the light is still the estimate or the user's (see `App::light_origin`).
    pub light_origin: crate::light::LightOrigin,
    /// Whether the shadow tool is on.
    pub shadow_tool: bool,
    /// Where the shadow falls, or why there is none (once the object is analysed).
    pub shadow_note: Option<String>,
    /// The fine-shading share the object's layers default to
    /// ([`crate::fine_shading::default_share`]), shown while the edit has none.
    pub fine_shading_default: f32,
}

/// Buttons the app acts on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControlAction {
    ResetLight,
    ResetPlacement,
    ResetAlbedo,
    ToggleShadowTool,
}

/// Label of the shadow tool's toggle.
pub const SHADOW_TOOL: &str = "Drag shadow";

/// Largest directional strength and ambient on the sliders (shading units;
/// real photos' decompositions give estimates from ~0.05 to ~3).
pub const MAX_STRENGTH: f32 = 10.0;
pub const MAX_AMBIENT: f32 = 5.0;

fn labelled_color(ui: &mut egui::Ui, label: &str, rgb: &mut [f32; 3]) -> egui::Response {
    ui.horizontal(|ui| {
        let l = ui.label(label);
        ui.color_edit_button_rgb(rgb).labelled_by(l.id)
    })
    .inner
}

/// Label of the switch that puts the light behind the object or in front of it.
pub const BEHIND: &str = "Behind the object";

/// Shows the panel; returns the buttons pressed and the light sphere's rectangle.
pub fn controls_ui(
    ui: &mut egui::Ui,
    edit: &mut Edit,
    info: &ControlsInfo,
) -> (Vec<ControlAction>, egui::Rect) {
    let mut actions = Vec::new();
    ui.heading("Light");
    let estimate_dir = info.estimate.map(|e| Vec3::from(e.direction));
    let sphere = ui
        .vertical_centered(|ui| {
            light_sphere_ui(ui, &mut edit.light, estimate_dir, info.shading_gain, 150.0)
        })
        .inner;
    let d = edit.light.direction;
    ui.label(format!(
        "direction ({:+.2}, {:+.2}, {:+.2})",
        d[0], d[1], d[2]
    ))
    .on_hover_text("Unit vector toward the light: x right, y up, z toward the viewer.");
    let mut behind = edit.light.is_behind();
    if ui
        .checkbox(&mut behind, BEHIND)
        .on_hover_text(format!(
            "Put the light on the far side of the object (a back light: the object's rim lights up and its shadow falls toward the camera; {}). The estimate is always in front.",
            Command::SwitchLightSide.shortcut_text(ui.ctx())
        ))
        .changed()
    {
        edit.light = edit.light.switched_side();
    }
    ui.add(
        Slider::new(&mut edit.light.strength, 0.0..=MAX_STRENGTH)
            .logarithmic(true)
            .smallest_positive(0.01)
            .text("Strength"),
    )
    .on_hover_text("Directional strength |l| in shading units.");
    ui.add(
        Slider::new(&mut edit.light.ambient, 0.0..=MAX_AMBIENT)
            .logarithmic(true)
            .smallest_positive(0.01)
            .text("Ambient"),
    )
    .on_hover_text("Ambient term c in shading units.");
    labelled_color(ui, "Light colour", &mut edit.light.color);
    labelled_color(ui, "Ambient colour", &mut edit.light.ambient_color);
    ui.horizontal(|ui| {
        ui.add_enabled_ui(info.estimate.is_some(), |ui| {
            if ui
                .button("Reset to estimate")
                .on_hover_text("Direction, strength and ambient of the fitted light (Ctrl+R)")
                .clicked()
            {
                actions.push(ControlAction::ResetLight);
            }
        });
        match info.light_origin {
            crate::light::LightOrigin::Estimated => ui.weak("estimated").on_hover_text(
                "The fitted light: the re-shading network may correct the object's shading level from the scene.",
            ),
            crate::light::LightOrigin::Set => ui.weak("set by you").on_hover_text(
                "You changed the light: the re-shading network stays near the level you set, adding shadows and occlusion (Reset to estimate or undo makes it the estimate again).",
            ),
        };
    });
    ui.checkbox(&mut edit.reshading, "Re-shading")
        .on_hover_text(format!(
            "Refine the Lambertian shading with the re-shading stage ({}); off shows the Lambertian shading",
            info.reshader
        ));
    ui.separator();

    ui.add_enabled_ui(info.has_object, |ui| {
        ui.heading("Shadow");
        shadow_ui(ui, &mut edit.shadow, info, &mut actions);
        ui.separator();
        ui.heading("Object");
        ui.add(
            Slider::new(&mut edit.placement.scale, 0.01..=8.0)
                .logarithmic(true)
                .text("Object scale"),
        )
        .on_hover_text("Size factor of the object image (also: mouse wheel over the object)");
        let c = edit.placement.center;
        ui.label(format!("centre ({:.0}, {:.0}) px", c[0], c[1]))
            .on_hover_text(
                "Drag the object in the composite pane; arrow keys nudge (Shift: 10 px).",
            );
        if ui.button("Reset placement").clicked() {
            actions.push(ControlAction::ResetPlacement);
        }
        let mut share = edit.fine_shading.unwrap_or(info.fine_shading_default);
        if ui
            .add(Slider::new(&mut share, 0.0..=1.0).text("Photo detail"))
            .on_hover_text(
                "How much of the object photo's fine shading (creases, folds, contact \
                 darkening) stays on it under the new light; the object is analysed again \
                 when the slider is let go",
            )
            .changed()
        {
            edit.fine_shading = Some(share);
        }
        ui.separator();

        ui.heading("Albedo");
        albedo_ui(
            ui,
            &mut edit.albedo,
            info.albedo_estimate.as_ref(),
            info.albedo_default_parts,
            &mut actions,
        );
    });
    (actions, sphere.rect)
}

fn shadow_ui(
    ui: &mut egui::Ui,
    s: &mut crate::shadow::ShadowSettings,
    info: &ControlsInfo,
    actions: &mut Vec<ControlAction>,
) {
    ui.checkbox(&mut s.enabled, "Cast shadow").on_hover_text(
        "The object's shadow on the background's shading (cast along the light, plus contact shadow at its base)",
    );
    ui.add_enabled_ui(s.enabled, |ui| {
        ui.add(Slider::new(&mut s.opacity, 0.0..=1.0).text("Opacity"))
            .on_hover_text("How much of the directional light a fully shadowed pixel loses");
        ui.add(Slider::new(&mut s.softness, 0.0..=4.0).text("Softness"))
            .on_hover_text("Penumbra growth with distance from the base, and contact-shadow size");
        if ui
            .selectable_label(info.shadow_tool, SHADOW_TOOL)
            .on_hover_text(
                "Drag in the composite pane from the object's foot to where its shadow's tip should fall: the light follows",
            )
            .clicked()
        {
            actions.push(ControlAction::ToggleShadowTool);
        }
    });
    if let Some(n) = &info.shadow_note {
        ui.weak(n);
    }
}

fn albedo_ui(
    ui: &mut egui::Ui,
    a: &mut AlbedoControls,
    estimate: Option<&AlbedoEdit>,
    default_parts: AlbedoParts,
    actions: &mut Vec<ControlAction>,
) {
    ui.checkbox(&mut a.auto, "Automatic harmonization")
        .on_hover_text(
            "Match the object's albedo statistics to its surroundings'. With the learned layers \
             the built-in estimate leaves the albedo as it is (the light's colour is in the \
             shading); with classical layers, or an albedo network, it applies",
        );
    ui.add_enabled(
        a.auto,
        Slider::new(&mut a.auto_strength, 0.0..=1.0).text("Auto strength"),
    );
    ui.add_enabled_ui(a.auto, |ui| {
        ui.horizontal_wrapped(|ui| {
            ui.label("Matches:");
            let mut p = a.parts.unwrap_or(default_parts);
            let before = p;
            ui.checkbox(&mut p.exposure, "exposure");
            ui.checkbox(&mut p.curve, "curve");
            ui.checkbox(&mut p.white_balance, "white balance");
            ui.checkbox(&mut p.saturation, "saturation");
            if p != before {
                a.parts = Some(p);
            }
        })
        .response
        .on_hover_text(
            "The parts of the object's albedo the automatic estimate moves toward its \
             surroundings'. Default: none with the learned layers (they keep the object's \
             own albedo), all with classical layers",
        );
    });
    if let (true, Some(e)) = (a.auto, estimate) {
        if e.is_identity() {
            ui.small("estimate: unchanged (the layers keep the object's own albedo)");
        } else {
            ui.small(format!(
                "estimate: {:+.2} EV, sat x{:.2}, curve x{:.2}, wb ({:.2}, {:.2}, {:.2})",
                e.exposure,
                e.saturation,
                e.curve,
                e.white_balance[0],
                e.white_balance[1],
                e.white_balance[2]
            ));
        }
    }
    ui.add(
        Slider::new(&mut a.exposure, -4.0..=4.0)
            .text("Exposure")
            .suffix(" EV"),
    );
    ui.add(Slider::new(&mut a.saturation, 0.0..=3.0).text("Saturation"));
    ui.add(Slider::new(&mut a.temperature, -2.0..=2.0).text("Temperature"))
        .on_hover_text("White balance: blue (-) to yellow (+)");
    ui.add(Slider::new(&mut a.tint, -2.0..=2.0).text("Tint"))
        .on_hover_text("White balance: green (-) to magenta (+)");
    ui.add(
        Slider::new(&mut a.curve, 0.25..=4.0)
            .logarithmic(true)
            .text("Tone curve"),
    )
    .on_hover_text(
        "Contrast: exponent of the tone curve around the object's mean (>1 more contrast)",
    );
    if ui.button("Reset albedo").clicked() {
        actions.push(ControlAction::ResetAlbedo);
    }
}
