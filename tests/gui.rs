//! The editor driven headless through egui_kittest: real widgets get real
//! pointer and key events, and the tests check the state they change.
//! Snapshot images (tests/snapshots/*.png) are regenerated with
//! `UPDATE_SNAPSHOTS=1 cargo test --test gui`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use eframe::egui::{self, Key, Modifiers, Pos2, Vec2};
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use relight::gui::controls::{BEHIND, SHADOW_TOOL};
use relight::gui::edit::LightEdit;
use relight::gui::light_sphere::{light_sphere_ui, LABEL as SPHERE};
use relight::gui::{EditorApp, EditorConfig};
use relight::light::LightOrigin;

fn config() -> EditorConfig {
    EditorConfig {
        demo_size: (320, 200),
        display_max: 400,
        ..EditorConfig::default()
    }
}

fn harness(app: EditorApp) -> Harness<'static, EditorApp> {
    Harness::builder()
        .with_size([1100.0, 760.0])
        .build_ui_state(|ui, app: &mut EditorApp| app.ui(ui), app)
}

/// Steps until the editor has no work left (jobs, pending analysis, re-shading).
/// Presses Ctrl+Z (one undo step) and lets the editor settle.
fn undo(h: &mut Harness<'static, EditorApp>) {
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    settle(h);
}

fn settle(h: &mut Harness<'static, EditorApp>) {
    let t0 = Instant::now();
    let mut idle = 0;
    while idle < 3 {
        h.step();
        if h.state().is_busy() {
            idle = 0;
            std::thread::sleep(Duration::from_millis(5));
        } else {
            idle += 1;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(180),
            "editor never settled"
        );
    }
}

fn demo_harness() -> Harness<'static, EditorApp> {
    let mut h = harness(EditorApp::new(config()));
    settle(&mut h);
    assert!(
        h.state().is_ready(),
        "demo not ready: {:?}",
        h.state().errors()
    );
    h
}

/// Presses at `from`, moves in `steps` steps to `to`, releases.
fn drag(h: &mut Harness<'static, EditorApp>, from: Pos2, to: Pos2, steps: usize) {
    h.hover_at(from);
    h.step();
    h.drag_at(from);
    h.step();
    for i in 1..=steps {
        let t = i as f32 / steps as f32;
        h.hover_at(from + (to - from) * t);
        h.step();
    }
    h.drop_at(to);
    h.step();
}

#[test]
fn dragging_on_the_sphere_sets_the_light_and_undo_restores_it() {
    let mut h = demo_harness();
    let before = h.state().edit.light;
    assert_eq!(h.state().light_origin(), LightOrigin::Estimated);
    let previews = h.state().stats.preview_times.len();
    let rect = h.get_by_label(SPHERE).rect();
    let c = rect.center();
    // Drag to the upper left of the sphere.
    let to = c + Vec2::new(-0.35 * rect.width(), -0.25 * rect.height());
    drag(&mut h, c, to, 6);
    settle(&mut h);
    let after = h.state().edit.light;
    assert!(after.direction[0] < -0.5, "{:?}", after.direction);
    assert!(after.direction[1] > 0.3, "{:?}", after.direction);
    assert!(after.direction[2] >= 0.0);
    assert_eq!(after.strength, before.strength);
    // The network is now told the light is the user's (its level is kept).
    assert_eq!(h.state().light_origin(), LightOrigin::Set);
    assert!(h.query_by_label("set by you").is_some());
    // Every drag frame updated the live preview.
    assert!(h.state().stats.preview_times.len() >= previews + 3);

    // One undo step for the whole drag.
    undo(&mut h);
    assert_eq!(h.state().edit.light, before);
    assert_eq!(
        h.state().light_origin(),
        LightOrigin::Estimated,
        "undone to the estimate"
    );
    h.key_press_modifiers(Modifiers::COMMAND.plus(Modifiers::SHIFT), Key::Z);
    settle(&mut h);
    assert_eq!(h.state().edit.light, after);
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.key_press_modifiers(Modifiers::COMMAND, Key::Y);
    settle(&mut h);
    assert_eq!(h.state().edit.light, after);
}

/// The demo at 900x600, analysed, Lambertian only (the refined shading
/// would land at its own time).
fn small_lambertian_harness() -> Harness<'static, EditorApp> {
    let cfg = EditorConfig {
        demo_size: (900, 600),
        display_max: 900,
        ..config()
    };
    let mut h = harness(EditorApp::new(cfg));
    h.state_mut().edit.reshading = false;
    settle(&mut h);
    assert!(h.state().is_ready(), "{:?}", h.state().errors());
    h
}

/// While the light is dragged the panes show a preview computed at their
/// own scale (drawn over the layer textures); once the pointer is released
/// it is redrawn at display resolution, the same pixels as a light set
/// without dragging.
#[test]
fn a_light_drag_previews_at_pane_scale_and_redraws_at_rest() {
    let mut h = small_lambertian_harness();
    let pane = h.get_by_label("Composite pane").rect();
    let shot = |h: &mut Harness<'static, EditorApp>| crop(&h.render().unwrap(), pane, 1.0);
    let rect = h.get_by_label(SPHERE).rect();
    let (from, to) = (
        rect.center() + Vec2::new(0.3 * rect.width(), 0.0),
        rect.center() + Vec2::new(-0.3 * rect.width(), -0.2 * rect.height()),
    );
    press_and_move(&mut h, from, to);
    wait_for_drag_shadow(&mut h);
    let scale = h.state().stats.preview_scale;
    assert!(scale > 0.1 && scale < 0.9, "drag frames at scale {scale}");
    let during = shot(&mut h);
    h.drop_at(to);
    h.step();
    settle(&mut h);
    assert_eq!(h.state().stats.preview_scale, 1.0, "not redrawn at rest");
    let rest = shot(&mut h);
    // The same light set without a drag: display resolution throughout.
    let light = h.state().edit.light;
    h.state_mut().edit.light = LightEdit::default().with_direction(glam::Vec3::new(0.6, 0.5, 0.6));
    settle(&mut h);
    h.state_mut().edit.light = light;
    settle(&mut h);
    assert_eq!(h.state().stats.preview_scale, 1.0);
    let direct = shot(&mut h);
    let differ = |x: &image::RgbaImage, y: &image::RgbaImage, tol: i32| {
        x.pixels()
            .zip(y.pixels())
            .filter(|(p, q)| (0..3).any(|c| (i32::from(p[c]) - i32::from(q[c])).abs() > tol))
            .count()
    };
    let n = rest.pixels().len();
    assert!(
        differ(&rest, &direct, 2) * 1000 <= n,
        "the rest frame is not the display-resolution one"
    );
    // The drag frame showed the same picture, coarser.
    let off = differ(&during, &rest, 24);
    assert!(off * 50 <= n, "{off} of {n} pixels far off during the drag");
}

/// A pane switched to in the middle of a light drag shows the dragged
/// light at once: the CPU drag frames compute only the images of the panes
/// on screen (the grid's composite and shading), so the Lambertian pane's
/// must be computed when it appears, not left at the light before the drag.
#[test]
fn a_pane_switched_to_mid_drag_shows_the_dragged_light() {
    let mut h = small_lambertian_harness();
    let lambertian = |h: &mut Harness<'static, EditorApp>| {
        let pane = h.get_by_label("Lambertian shading pane").rect();
        crop(&h.render().unwrap(), pane, 1.0)
    };
    // The Lambertian pane under the light before the drag, then back to the grid.
    h.key_press(Key::Num8);
    settle(&mut h);
    let before = lambertian(&mut h);
    h.key_press(Key::Num8);
    settle(&mut h);
    assert!(h.query_by_label("Albedo pane").is_some());
    let rect = h.get_by_label(SPHERE).rect();
    let (from, to) = (
        rect.center() + Vec2::new(0.35 * rect.width(), 0.0),
        rect.center() + Vec2::new(-0.35 * rect.width(), -0.1 * rect.height()),
    );
    press_and_move(&mut h, from, to);
    // (The shadow's landing redraws the preview whatever the panes show.)
    wait_for_drag_shadow(&mut h);
    h.key_press(Key::Num8);
    h.step();
    h.step();
    let during = lambertian(&mut h);
    h.drop_at(to);
    h.step();
    settle(&mut h);
    let rest = lambertian(&mut h);
    let mean_diff = |x: &image::RgbaImage, y: &image::RgbaImage| {
        let sum: i64 = x
            .pixels()
            .zip(y.pixels())
            .map(|(p, q)| {
                (0..3)
                    .map(|c| i64::from((i32::from(p[c]) - i32::from(q[c])).abs()))
                    .sum::<i64>()
            })
            .sum();
        sum as f64 / (3 * x.pixels().len()) as f64
    };
    let (stale, shown) = (mean_diff(&before, &rest), mean_diff(&during, &rest));
    assert!(
        stale > 0.5,
        "the drag did not change the Lambertian shading ({stale})"
    );
    assert!(
        shown * 4.0 < stale,
        "mid-drag the pane showed {shown} codes off the dragged light, the old light is {stale} off"
    );
}

/// An editor whose live preview runs in the shader (`gui::gpu_preview`), on
/// a kittest harness with its own wgpu render state, analysed and settled
/// (Lambertian only: the refined shading would land at its own time).
fn gpu_harness(cfg: EditorConfig) -> Harness<'static, EditorApp> {
    let rs = egui_kittest::wgpu::create_render_state(
        egui_kittest::wgpu::default_wgpu_setup(),
        eframe::egui_wgpu::RendererOptions::PREDICTABLE,
    );
    let target = relight::gui::gpu_preview::GpuTarget {
        format: rs.target_format,
    };
    let mut app = EditorApp::new(cfg);
    app.set_gpu_target(Some(target));
    let mut h = Harness::builder()
        .with_size([1100.0, 760.0])
        .renderer(egui_kittest::wgpu::WgpuTestRenderer::from_render_state(rs))
        .build_ui_state(|ui, app: &mut EditorApp| app.ui(ui), app);
    h.state_mut().edit.reshading = false;
    settle(&mut h);
    assert!(h.state().is_ready(), "{:?}", h.state().errors());
    h
}

/// Steps a held drag until the shadow cast for its last light has landed
/// and is shown (drag frames show the previous cast until then).
fn wait_for_drag_shadow(h: &mut Harness<'static, EditorApp>) {
    for _ in 0..400 {
        h.step();
        if !h.state().shadow_casting() && !h.state().shadow_stale() {
            h.step();
            return;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    panic!("the drag's shadow never landed");
}

/// Presses at `from` and moves in four steps to `to`, not released.
fn press_and_move(h: &mut Harness<'static, EditorApp>, from: Pos2, to: Pos2) {
    h.hover_at(from);
    h.step();
    h.drag_at(from);
    h.step();
    for i in 1..=4 {
        h.hover_at(from + (to - from) * (i as f32 / 4.0));
        h.step();
    }
    h.step();
}

/// Presses on the light sphere and drags across it, not released, until
/// the shadow cast for the last light has landed (drag frames show the
/// previous cast until then).
fn hold_light_drag(h: &mut Harness<'static, EditorApp>) -> Pos2 {
    let rect = h.get_by_label(SPHERE).rect();
    let (from, to) = (
        rect.center() + Vec2::new(0.3 * rect.width(), 0.1 * rect.height()),
        rect.center() + Vec2::new(-0.35 * rect.width(), -0.1 * rect.height()),
    );
    press_and_move(h, from, to);
    wait_for_drag_shadow(h);
    assert!(
        h.state().stats.preview_gpu,
        "the drag frame was not drawn by the GPU"
    );
    to
}

/// Per pane: (pixels more than `tol` codes off, mean difference in codes).
fn pixel_difference(a: &image::RgbaImage, b: &image::RgbaImage, tol: i32) -> (usize, f64) {
    let mut far = 0;
    let mut sum = 0i64;
    for (p, q) in a.pixels().zip(b.pixels()) {
        let d: Vec<i32> = (0..3)
            .map(|c| (i32::from(p[c]) - i32::from(q[c])).abs())
            .collect();
        far += usize::from(d.iter().any(|&v| v > tol));
        sum += d.iter().map(|&v| i64::from(v)).sum::<i64>();
    }
    (far, sum as f64 / (3 * a.pixels().len().max(1)) as f64)
}

/// With a wgpu target the drag frames are drawn by the preview shader
/// (`gui::gpu_preview`): the composite and shading panes during a drag show
/// what the CPU's display-resolution pass shows at rest for the same light,
/// shadow included, within a few codes (the panes sample the layer
/// textures with linear filtering; the shader takes the nearest display
/// pixel), and the rest frame replaces the GPU drawing.
#[test]
fn a_gpu_drag_frame_draws_what_the_cpu_draws_at_rest() {
    let mut h = gpu_harness(EditorConfig {
        demo_size: (900, 600),
        display_max: 900,
        ..config()
    });
    let panes = [
        h.get_by_label("Composite pane").rect(),
        h.get_by_label("Shading pane").rect(),
    ];
    let shots = |h: &mut Harness<'static, EditorApp>| {
        let img = h.render().unwrap();
        panes.map(|p| crop(&img, p, 1.0))
    };
    let before = shots(&mut h);
    let to = hold_light_drag(&mut h);
    let during = shots(&mut h);
    h.drop_at(to);
    h.step();
    settle(&mut h);
    let rest = shots(&mut h);
    // The drag changed the picture (a GPU pass that drew nothing would
    // leave the frame before the drag on screen).
    let (moved, _) = pixel_difference(&before[0], &rest[0], 24);
    assert!(
        moved * 50 > rest[0].pixels().len(),
        "the light drag changed {moved} pixels"
    );
    for (k, (d, r)) in during.iter().zip(&rest).enumerate() {
        let n = r.pixels().len();
        let (far, mean) = pixel_difference(d, r, 24);
        assert!(far * 100 <= n, "pane {k}: {far} of {n} pixels far off");
        assert!(mean < 1.5, "pane {k}: mean difference {mean:.2} codes");
    }
}

/// Zoomed in (a maximised pane shows each display pixel over several screen
/// pixels, the layer texture magnified with nearest sampling), the shader's
/// drag frame and the CPU's rest frame sample the same display pixels:
/// they agree within one code nearly everywhere, shadow included (on
/// lavapipe: every pixel identical).
#[test]
fn zoomed_in_the_gpu_preview_matches_the_cpu_within_a_code() {
    let mut h = gpu_harness(config());
    h.key_press(Key::Num1);
    settle(&mut h);
    let pane = h.get_by_label("Composite pane").rect();
    let shot = |h: &mut Harness<'static, EditorApp>| crop(&h.render().unwrap(), pane, 1.0);
    let before = shot(&mut h);
    let to = hold_light_drag(&mut h);
    let during = shot(&mut h);
    h.drop_at(to);
    h.step();
    settle(&mut h);
    let rest = shot(&mut h);
    let n = rest.pixels().len();
    let (moved, _) = pixel_difference(&before, &rest, 24);
    assert!(moved * 50 > n, "the light drag changed {moved} pixels");
    // Texel boundaries that fall on a screen pixel's centre, and another
    // GPU's `pow`, may round either way: allow a thin fraction.
    let (off, mean) = pixel_difference(&during, &rest, 1);
    assert!(off * 1000 <= n, "{off} of {n} pixels more than a code off");
    assert!(mean < 0.1, "mean difference {mean:.3} codes");
}

#[test]
fn dragging_the_shadow_sets_the_light_and_undo_restores_it() {
    let mut h = demo_harness();
    let before = h.state().edit.light;
    assert!(
        h.state().shadow_region().is_some(),
        "the demo object casts a shadow"
    );
    h.get_by_label(SHADOW_TOOL).click();
    settle(&mut h);
    assert!(h.state().shadow_tool());
    let foot = h
        .state()
        .shadow_foot_screen()
        .expect("the demo object stands on a floor");
    // Drag the shadow's tip to the right of the foot and a little back: the light comes from the left.
    drag(&mut h, foot, foot + Vec2::new(90.0, -12.0), 6);
    settle(&mut h);
    let after = h.state().edit.light;
    assert!(after.direction[0] < -0.3, "{:?}", after.direction);
    assert!(after.direction[2] >= 0.0);
    assert_eq!(after.strength, before.strength);
    assert_eq!(after.ambient, before.ambient);
    assert_eq!(h.state().light_origin(), LightOrigin::Set);
    let region = h.state().shadow_region().expect("still a shadow");
    // Now to the left: the light swings to the right.
    drag(&mut h, foot, foot + Vec2::new(-90.0, -12.0), 6);
    settle(&mut h);
    assert!(h.state().edit.light.direction[0] > 0.3);
    assert_ne!(h.state().shadow_region(), Some(region), "the shadow moved");
    // One undo step per drag.
    undo(&mut h);
    assert_eq!(h.state().edit.light, after);
    undo(&mut h);
    assert_eq!(h.state().edit.light, before);
    // Off: the composite pane drags the object again.
    h.get_by_label(SHADOW_TOOL).click();
    settle(&mut h);
    assert!(!h.state().shadow_tool());
}

#[test]
fn the_light_goes_behind_the_object_and_its_shadow_comes_toward_the_camera() {
    let mut h = demo_harness();
    let before = h.state().edit.light;
    assert!(!before.is_behind(), "the estimate is in front");
    let front_shadow = h
        .state()
        .shadow_region()
        .expect("the demo object casts a shadow");
    h.get_by_label(BEHIND).click();
    settle(&mut h);
    let behind = h.state().edit.light;
    assert!(behind.is_behind(), "{:?}", behind.direction);
    // Mirrored through the image plane: same side, same height.
    let (b, f) = (behind.direction, before.direction);
    assert!((b[0] * f[1] - b[1] * f[0]).abs() < 1e-4, "{b:?} vs {f:?}");
    assert_eq!(h.state().light_origin(), LightOrigin::Set);
    // The shadow no longer falls behind the object (up the floor) but in
    // front of it, lower in the image (the demo's ball stands near the
    // bottom edge, which clips both regions).
    let back_shadow = h.state().shadow_region().expect("still a shadow");
    let centre = |r: relight::buffer::Rect| r.y as f32 + r.height as f32 / 2.0;
    assert!(
        back_shadow.y > front_shadow.y + 20 && centre(back_shadow) > centre(front_shadow) + 20.0,
        "{back_shadow:?} vs {front_shadow:?}"
    );
    // A drag on the sphere keeps the light behind.
    let rect = h.get_by_label(SPHERE).rect();
    let c = rect.center();
    drag(
        &mut h,
        c,
        c + Vec2::new(0.3 * rect.width(), -0.2 * rect.height()),
        6,
    );
    settle(&mut h);
    let dragged = h.state().edit.light;
    assert!(
        dragged.is_behind() && dragged.direction[0] > 0.3,
        "{:?}",
        dragged.direction
    );
    // Undo: the drag, then the switch.
    undo(&mut h);
    assert_eq!(h.state().edit.light, behind);
    undo(&mut h);
    assert_eq!(h.state().edit.light, before);
    // The command does the same as the switch.
    h.key_press_modifiers(Modifiers::COMMAND, Key::L);
    settle(&mut h);
    assert_eq!(h.state().edit.light, behind);
}

#[test]
fn sliders_change_ambient_and_strength() {
    let mut h = demo_harness();
    h.get_by_role_and_label(egui::Role::Slider, "Ambient")
        .set_value_accesskit(0.7);
    settle(&mut h);
    assert!((h.state().edit.light.ambient - 0.7).abs() < 1e-3);
    h.get_by_role_and_label(egui::Role::Slider, "Strength")
        .set_value_accesskit(2.5);
    settle(&mut h);
    assert!((h.state().edit.light.strength - 2.5).abs() < 1e-3);
    // Two gestures, two undo steps.
    undo(&mut h);
    assert!((h.state().edit.light.ambient - 0.7).abs() < 1e-3);
    assert!((h.state().edit.light.strength - 2.5).abs() > 1e-3);
    // Reset to estimate brings the fitted light back.
    h.get_by_label("Reset to estimate").click();
    settle(&mut h);
    let est = h.state().estimate().unwrap();
    assert_eq!(h.state().edit.light.ambient, est.ambient);
    assert_eq!(h.state().light_origin(), LightOrigin::Estimated);
}

/// The "Matches:" ticks pick the parts of the automatic albedo estimate:
/// a tick is one undo step, and Reset albedo keeps them.
#[test]
fn the_albedo_ticks_pick_the_estimates_parts_and_undo_restores_them() {
    let mut h = demo_harness();
    assert_eq!(h.state().edit.albedo.parts, None);
    let before = h.state().edit.albedo;
    h.get_by_role_and_label(egui::Role::CheckBox, "white balance")
        .click_accesskit();
    settle(&mut h);
    let first = h.state().edit.albedo.parts.expect("a tick names the parts");
    h.get_by_role_and_label(egui::Role::CheckBox, "white balance")
        .click_accesskit();
    settle(&mut h);
    let second = h.state().edit.albedo.parts.expect("still named");
    assert_ne!(first.white_balance, second.white_balance);
    assert_eq!(
        (first.exposure, first.curve, first.saturation),
        (second.exposure, second.curve, second.saturation)
    );
    // Reset albedo clears the hand adjustments (none here), not the parts.
    h.get_by_label("Reset albedo").click_accesskit();
    settle(&mut h);
    assert_eq!(h.state().edit.albedo.parts, Some(second));
    undo(&mut h);
    assert_eq!(h.state().edit.albedo.parts, Some(first));
    undo(&mut h);
    assert_eq!(h.state().edit.albedo, before);
}

/// A placement's first preview comes with its analysis (`FirstPreview`):
/// the frame that takes the analysed object in already shows it relit, with
/// no frame of the naive paste in between.
#[test]
fn a_placement_is_shown_relit_in_the_frame_its_analysis_lands() {
    let mut h = harness(EditorApp::new(config()));
    let t0 = Instant::now();
    loop {
        h.step();
        if h.state().analysed_at_display_resolution().is_some() {
            assert!(
                h.state().is_editable(),
                "the analysis landed without its preview"
            );
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(180),
            "never analysed: {:?}",
            h.state().errors()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    settle(&mut h);
    assert!(h.state().is_ready() && h.state().errors().is_empty());
}

#[test]
fn dragging_the_object_moves_it_and_reanalyses() {
    let mut h = demo_harness();
    let p0 = h.state().edit.placement;
    let from = h.state().object_screen_center().unwrap();
    drag(&mut h, from, from + Vec2::new(40.0, -10.0), 5);
    // While the new placement waits for analysis, the editor is busy (fast preview shown).
    settle(&mut h);
    let p1 = h.state().edit.placement;
    assert!(p1.center[0] > p0.center[0] + 5.0, "{p0:?} -> {p1:?}");
    assert!(p1.center[1] < p0.center[1]);
    assert!(h.state().is_ready());
    // Arrow keys nudge; the object may leave the frame partly.
    for _ in 0..3 {
        h.key_press_modifiers(Modifiers::SHIFT, Key::ArrowLeft);
    }
    settle(&mut h);
    assert!(h.state().edit.placement.center[0] < p1.center[0] - 20.0);
    // Nudges in quick succession are one gesture: one undo step back to p1.
    undo(&mut h);
    assert_eq!(h.state().edit.placement, p1);
    assert!(h.state().errors().is_empty(), "{:?}", h.state().errors());
}

#[test]
fn digit_keys_switch_layers() {
    let mut h = demo_harness();
    assert!(h.query_by_label("Normals pane").is_some());
    h.key_press(Key::Num3);
    settle(&mut h);
    assert!(h.query_by_label("Shading pane").is_some());
    assert!(h.query_by_label("Albedo pane").is_none());
    h.key_press(Key::Escape);
    settle(&mut h);
    assert!(h.query_by_label("Albedo pane").is_some());
}

/// A pane outside the grid shows the placed object too: its texture is made
/// when first drawn (`layer_textures`), with the placement's block in it.
#[test]
fn a_pane_first_drawn_after_the_placement_shows_the_object() {
    let mut h = demo_harness();
    h.key_press(Key::Num6);
    settle(&mut h);
    let pane = h.get_by_label("Mask pane").rect();
    let img = h.render().unwrap();
    let mask = crop(&img, pane, 1.0);
    let white = mask.pixels().filter(|p| p.0[0] > 200).count();
    let share = white as f64 / f64::from(mask.width() * mask.height());
    // The demo ball covers a sixth or so of the frame; the scene's own mask is black.
    assert!((0.03..0.5).contains(&share), "white share {share}");
}

fn set_text(h: &mut Harness<'static, EditorApp>, label: &str, text: &str) {
    h.get_by_label(label).focus();
    h.step();
    h.key_press_modifiers(Modifiers::COMMAND, Key::A);
    h.step();
    h.get_by_label(label).type_text(text);
    h.step();
}

#[test]
fn export_writes_the_composite_and_the_layers() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = demo_harness();
    h.key_press_modifiers(Modifiers::COMMAND, Key::E);
    settle(&mut h);
    let out = dir.path().join("out.png");
    set_text(&mut h, "Composite file", out.to_str().unwrap());
    h.get_by_label("Export composite").click();
    settle(&mut h);
    assert!(h.state().errors().is_empty(), "{:?}", h.state().errors());
    let img = image::open(&out).unwrap();
    assert_eq!((img.width(), img.height()), (320, 200));
    assert_eq!(img.color(), image::ColorType::Rgb16);
    // EXR.
    h.get_by_label("EXR (linear float)").click();
    settle(&mut h);
    h.get_by_label("Export composite").click();
    settle(&mut h);
    assert!(out.with_extension("exr").is_file());
    // All layers.
    let layers = dir.path().join("layers");
    set_text(&mut h, "Layers folder", layers.to_str().unwrap());
    h.get_by_label("Export all layers").click();
    settle(&mut h);
    assert!(h.state().errors().is_empty(), "{:?}", h.state().errors());
    for f in relight::pipeline::layer_names().chain([relight::gui::session::LAYERS_COMPOSITE]) {
        assert!(layers.join(f).is_file(), "missing {f}");
    }
    // No temporary files left behind.
    assert!(std::fs::read_dir(dir.path()).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .ends_with(".tmp")));
}

#[derive(Debug)]
struct Dropped(PathBuf);

impl egui::DroppedFile for Dropped {
    fn path(&self) -> &Path {
        &self.0
    }
    fn bytes(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| e.to_string())
    }
}

fn drop_file(h: &mut Harness<'static, EditorApp>, path: &Path, right_half: bool) {
    let pane = h.get_by_label("Composite pane").rect();
    let x = if right_half {
        pane.right() - 10.0
    } else {
        20.0
    };
    h.hover_at(Pos2::new(x, pane.center().y));
    h.step();
    h.input_mut()
        .dropped_files
        .push(Arc::new(Dropped(path.to_owned())));
    h.step();
}

#[test]
fn a_corrupt_file_shows_an_error_and_keeps_the_session() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.png");
    std::fs::write(&bad, b"\x89PNG\r\n\x1a\nthis is not a png").unwrap();
    let mut h = demo_harness();
    let light = h.state().edit.light;
    drop_file(&mut h, &bad, false);
    settle(&mut h);
    let errors = h.state().errors().join("\n");
    assert!(errors.contains("broken.png"), "{errors}");
    assert!(h.query_by_label_contains("cannot decode").is_some());
    // The session is intact: still the demo scene, same light, still ready.
    assert!(h.state().has_scene());
    assert!(h.state().background_path().is_none());
    assert_eq!(h.state().edit.light, light);
    assert!(h.state().is_ready());
    h.get_by_label("Dismiss").click();
    settle(&mut h);
    assert!(h.state().errors().is_empty());

    // A malformed project, too.
    let proj = dir.path().join("x.relight.json");
    std::fs::write(&proj, "{\"version\": 1, \"edit\": 3}").unwrap();
    drop_file(&mut h, &proj, true);
    settle(&mut h);
    let errors = h.state().errors().join("\n");
    assert!(errors.contains("malformed project"), "{errors}");
    assert_eq!(h.state().edit.light, light);
}

#[test]
fn a_saved_project_reopens_with_its_edit() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = demo_harness();
    h.get_by_role_and_label(egui::Role::Slider, "Ambient")
        .set_value_accesskit(0.9);
    settle(&mut h);
    let p = dir.path().join("demo.relight.json");
    h.state_mut().save_project(&p);
    let edit = h.state().edit;
    let mut h2 = harness(EditorApp::new(EditorConfig {
        project: Some(p),
        ..config()
    }));
    settle(&mut h2);
    assert!(h2.state().is_ready());
    assert_eq!(h2.state().edit, edit);
    assert_eq!(
        h2.state().light_origin(),
        LightOrigin::Set,
        "the ambient was set"
    );
    // A project saved with the estimated light reopens with it as the estimate.
    let q = dir.path().join("estimate.relight.json");
    let mut h3 = demo_harness();
    h3.state_mut().save_project(&q);
    let mut h4 = harness(EditorApp::new(EditorConfig {
        project: Some(q),
        ..config()
    }));
    settle(&mut h4);
    assert_eq!(h4.state().light_origin(), LightOrigin::Estimated);
}

fn crop(img: &image::RgbaImage, r: egui::Rect, ppp: f32) -> image::RgbaImage {
    let x = (r.min.x * ppp).round() as u32;
    let y = (r.min.y * ppp).round() as u32;
    let w = ((r.width() * ppp).round() as u32).min(img.width() - x);
    let h = ((r.height() * ppp).round() as u32).min(img.height() - y);
    image::imageops::crop_imm(img, x, y, w, h).to_image()
}

/// The light sphere alone with `light` (the estimate at a fixed spot), as snapshot `name`.
fn sphere_snapshot(light: LightEdit, name: &str) {
    let mut h = Harness::builder().with_size([170.0, 170.0]).build_ui_state(
        |ui, l: &mut LightEdit| {
            light_sphere_ui(ui, l, Some(glam::Vec3::new(0.3, 0.3, 0.9)), 1.0, 150.0);
        },
        light,
    );
    h.run();
    h.snapshot(name);
}

#[test]
fn snapshot_light_sphere() {
    let light = LightEdit::default().with_direction(glam::Vec3::new(-0.6, 0.5, 0.62));
    sphere_snapshot(light, "light_sphere");
}

#[test]
fn snapshot_light_sphere_behind() {
    // The same light behind the object: a lit rim at the upper left, the dot hollow.
    let light = LightEdit::default()
        .with_direction(glam::Vec3::new(-0.6, 0.5, 0.62))
        .switched_side();
    sphere_snapshot(light, "light_sphere_behind");
}

#[test]
fn snapshot_relit_demo_composite() {
    let mut h = demo_harness();
    // A fixed light, so the picture does not depend on the estimate's details.
    h.state_mut().edit.light = LightEdit::default().with_direction(glam::Vec3::new(-0.7, 0.4, 0.6));
    h.key_press(Key::Num1);
    settle(&mut h);
    let pane = h.get_by_label("Composite pane").rect();
    let img = h.render().unwrap();
    let small = image::imageops::thumbnail(&crop(&img, pane, 1.0), 360, 240);
    egui_kittest::image_snapshot(&small, "demo_composite_lit_from_left");
    // Pixels: light from the left makes the ball's left half brighter than from the right.
    let c = h.state().object_screen_center().unwrap();
    let lum = |img: &image::RgbaImage, dx: f32| {
        let p = img.get_pixel((c.x + dx) as u32, c.y as u32).0;
        u32::from(p[0]) + u32::from(p[1]) + u32::from(p[2])
    };
    let left_lit = lum(&img, -25.0);
    h.state_mut().edit.light = LightEdit::default().with_direction(glam::Vec3::new(0.7, 0.4, 0.6));
    settle(&mut h);
    let img2 = h.render().unwrap();
    assert!(
        left_lit > lum(&img2, -25.0) + 20,
        "{left_lit} vs {}",
        lum(&img2, -25.0)
    );
}

/// A crop larger than the working size is analysed small first (editable
/// sooner), then again at the display resolution, which replaces it once
/// the object rests; the refined composite matches a direct analysis.
#[test]
fn a_large_crop_is_analysed_at_the_working_size_then_refined() {
    let quick_cfg = EditorConfig {
        working_size: 48,
        ..config()
    };
    let mut h = harness(EditorApp::new(quick_cfg));
    // The first analysis shown is the working-size one.
    let t0 = Instant::now();
    while h.state().analysed_at_display_resolution().is_none() {
        h.step();
        std::thread::sleep(Duration::from_millis(2));
        assert!(t0.elapsed() < Duration::from_secs(120), "never analysed");
    }
    assert_eq!(h.state().analysed_at_display_resolution(), Some(false));
    assert!(h.state().is_busy(), "a refinement is due");
    settle(&mut h);
    assert!(h.state().is_ready());
    assert_eq!(h.state().analysed_at_display_resolution(), Some(true));
    assert!(h.state().errors().is_empty(), "{:?}", h.state().errors());
    let names: Vec<String> = h
        .state()
        .job_log()
        .iter()
        .map(|(_, t)| t.name.clone())
        .collect();
    assert!(names.iter().any(|n| n.starts_with("Refining")), "{names:?}");
    // Same light on both: the refined panes equal a direct display-resolution analysis.
    let light = LightEdit::default().with_direction(glam::Vec3::new(-0.6, 0.5, 0.6));
    h.state_mut().edit.light = light;
    settle(&mut h);
    let mut direct = harness(EditorApp::new(EditorConfig {
        working_size: 10_000,
        ..config()
    }));
    settle(&mut direct);
    assert_eq!(direct.state().analysed_at_display_resolution(), Some(true));
    direct.state_mut().edit.light = light;
    settle(&mut direct);
    let pane = h.get_by_label("Composite pane").rect();
    let (a, b) = (h.render().unwrap(), direct.render().unwrap());
    let (a, b) = (crop(&a, pane, 1.0), crop(&b, pane, 1.0));
    let differing = a
        .pixels()
        .zip(b.pixels())
        .filter(|(p, q)| (0..3).any(|k| p.0[k].abs_diff(q.0[k]) > 2))
        .count();
    assert!(
        differing * 1000 <= (a.width() * a.height()) as usize,
        "{differing} pixels differ"
    );
}

/// Moving the object away and back gives the same panes: the re-analysis
/// writes only the regions that change, and the old object's crop (and its
/// shadow) is put back to the scene's pixels, not left behind.
#[test]
fn moving_the_object_away_and_back_leaves_nothing_behind() {
    let mut h = demo_harness();
    h.state_mut().edit.light = LightEdit::default().with_direction(glam::Vec3::new(-0.6, 0.5, 0.6));
    settle(&mut h);
    let panes: Vec<egui::Rect> = ["Albedo", "Shading", "Normals", "Composite"]
        .iter()
        .map(|n| h.get_by_label(&format!("{n} pane")).rect())
        .collect();
    let shot = |h: &mut Harness<'static, EditorApp>| -> Vec<image::RgbaImage> {
        let img = h.render().unwrap();
        panes.iter().map(|&r| crop(&img, r, 1.0)).collect()
    };
    let before = shot(&mut h);
    let home = h.state().edit.placement;
    let w = h.state().full_size().unwrap()[0] as f32;
    h.state_mut().edit.placement.center[0] =
        home.center[0] + if home.center[0] > w / 2.0 { -0.3 } else { 0.3 } * w;
    settle(&mut h);
    let away = shot(&mut h);
    h.state_mut().edit.placement = home;
    settle(&mut h);
    let back = shot(&mut h);
    for (k, ((b, a), r)) in before.iter().zip(&away).zip(&back).enumerate() {
        let differ = |x: &image::RgbaImage, y: &image::RgbaImage| {
            x.pixels()
                .zip(y.pixels())
                .filter(|(p, q)| (0..3).any(|c| (i32::from(p[c]) - i32::from(q[c])).abs() > 3))
                .count()
        };
        assert!(
            differ(b, a) > 100,
            "pane {k}: moving the object changed nothing"
        );
        let n = differ(b, r);
        assert!(
            n * 1000 <= b.pixels().len(),
            "pane {k}: {n} pixels differ after moving back"
        );
    }
}

/// Normals and re-shading stages that panic while `fail` is set (else the
/// classical normals and the pass-through).
struct Faulty {
    fail: Arc<std::sync::atomic::AtomicBool>,
    normals: relight::normals::ClassicalNormals,
}

impl Faulty {
    fn check(&self, what: &str) {
        if self.fail.load(std::sync::atomic::Ordering::SeqCst) {
            panic!("injected {what} fault");
        }
    }
}

impl relight::normals::NormalsEstimator for Faulty {
    fn name(&self) -> &str {
        "faulty normals"
    }
    fn scene_normals(
        &self,
        image: &relight::buffer::Rgb,
        shading: &relight::buffer::Plane,
    ) -> relight::Result<relight::buffer::Normals> {
        self.check("normals");
        self.normals.scene_normals(image, shading)
    }
    fn object_normals(
        &self,
        image: &relight::buffer::Rgb,
        shading: &relight::buffer::Plane,
        mask: &relight::buffer::Plane,
    ) -> relight::Result<relight::buffer::Normals> {
        self.check("normals");
        self.normals.object_normals(image, shading, mask)
    }
}

impl relight::reshade::Reshader for Faulty {
    fn name(&self) -> &str {
        "faulty re-shader"
    }
    fn reshade(
        &self,
        input: &relight::reshade::ReshadeInput<'_>,
    ) -> relight::Result<relight::buffer::Plane> {
        self.check("re-shade");
        relight::reshade::NoReshade.reshade(input)
    }
}

/// A panic in each kind of background job (object analysis, re-shading)
/// and a failing export each show an error, and the session stays usable:
/// the edit is kept and the next job succeeds.
#[test]
fn a_fault_in_any_background_job_shows_an_error_and_keeps_the_session() {
    use std::sync::atomic::Ordering;
    let fail = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let faulty = Arc::new(Faulty {
        fail: Arc::clone(&fail),
        normals: relight::normals::ClassicalNormals::default(),
    });
    let mut cfg = config();
    cfg.stages.normals = faulty.clone();
    cfg.stages.reshader = faulty;
    let mut h = harness(EditorApp::new(cfg));
    settle(&mut h);
    assert!(h.state().is_ready(), "{:?}", h.state().errors());

    // Object analysis: a nudge re-analyses the object; its normals panic.
    fail.store(true, Ordering::SeqCst);
    let light = h.state().edit.light;
    h.key_press_modifiers(Modifiers::SHIFT, Key::ArrowLeft);
    settle(&mut h);
    let errors = h.state().errors().join("\n");
    assert!(errors.contains("injected normals fault"), "{errors}");
    assert_eq!(h.state().edit.light, light);
    assert!(h.state().has_scene());
    fail.store(false, Ordering::SeqCst);
    h.get_by_label("Dismiss").click();
    h.key_press_modifiers(Modifiers::SHIFT, Key::ArrowRight);
    settle(&mut h);
    assert!(h.state().is_ready(), "{:?}", h.state().errors());
    assert!(h.state().errors().is_empty(), "{:?}", h.state().errors());

    // Scene analysis: a new background whose analysis panics; the old scene stays.
    let dir = tempfile::tempdir().unwrap();
    let bg = dir.path().join("room.png");
    image::RgbImage::from_fn(160, 100, |x, y| {
        image::Rgb([(x + 60) as u8, (y + 80) as u8, 120])
    })
    .save(&bg)
    .unwrap();
    fail.store(true, Ordering::SeqCst);
    drop_file(&mut h, &bg, false);
    settle(&mut h);
    let errors = h.state().errors().join("\n");
    assert!(errors.contains("injected normals fault"), "{errors}");
    assert!(h.state().has_scene() && h.state().background_path().is_none());
    fail.store(false, Ordering::SeqCst);
    h.get_by_label("Dismiss").click();
    drop_file(&mut h, &bg, false);
    settle(&mut h);
    assert!(h.state().errors().is_empty(), "{:?}", h.state().errors());
    assert_eq!(h.state().background_path(), Some(bg.as_path()));

    // Re-shading: a light change reruns the re-shader, which panics.
    fail.store(true, Ordering::SeqCst);
    h.state_mut().edit.light = LightEdit::default().with_direction(glam::Vec3::new(0.6, 0.5, 0.6));
    settle(&mut h);
    let errors = h.state().errors().join("\n");
    assert!(errors.contains("re-shader"), "{errors}");
    fail.store(false, Ordering::SeqCst);
    h.get_by_label("Dismiss").click();
    h.state_mut().edit.light = LightEdit::default().with_direction(glam::Vec3::new(-0.6, 0.5, 0.6));
    settle(&mut h);
    assert!(h.state().errors().is_empty(), "{:?}", h.state().errors());

    // Export: into a folder that cannot be made (its parent is a file).
    let blocker = dir.path().join("file.txt");
    std::fs::write(&blocker, b"x").unwrap();
    h.key_press_modifiers(Modifiers::COMMAND, Key::E);
    settle(&mut h);
    let bad = blocker.join("out.png");
    set_text(&mut h, "Composite file", bad.to_str().unwrap());
    h.get_by_label("Export composite").click();
    settle(&mut h);
    let errors = h.state().errors().join("\n");
    assert!(errors.contains("out.png"), "{errors}");
    h.get_by_label("Dismiss").click();
    let good = dir.path().join("good.png");
    set_text(&mut h, "Composite file", good.to_str().unwrap());
    h.get_by_label("Export composite").click();
    settle(&mut h);
    assert!(h.state().errors().is_empty(), "{:?}", h.state().errors());
    assert!(good.is_file());
    assert!(h.state().is_ready());
}

/// The shortcuts window lists every registry command with its shortcut,
/// and the menus' entries run the same commands as the keys.
#[test]
fn the_shortcuts_window_and_the_menus_read_the_command_registry() {
    use relight::gui::commands::COMMANDS;
    let mut h = demo_harness();
    // Edit > Reset light to estimate, after a light change, as Ctrl+R does.
    let estimate = h.state().edit.light;
    h.state_mut().edit.light = LightEdit::default().with_direction(glam::Vec3::new(0.6, 0.5, 0.6));
    settle(&mut h);
    h.get_by_label("Edit").click();
    h.run();
    h.get_by_label_contains("Reset light to estimate").click();
    settle(&mut h);
    assert_eq!(h.state().edit.light, estimate);
    h.get_by_label("Help").click();
    h.run();
    h.get_by_label("Shortcuts").click();
    settle(&mut h);
    for info in COMMANDS {
        assert!(
            h.query_by_label(info.help).is_some(),
            "{:?} missing from the shortcuts window",
            info.command
        );
    }
}

/// Environment variable that turns [`autosave_child_session`] on: the folder
/// it autosaves into and reports through.
const CHILD_ENV: &str = "RELIGHT_AUTOSAVE_CHILD";

#[test]
#[ignore = "the child half of a_killed_editor_is_offered_its_session_and_restores_it"]
fn autosave_child_session() {
    let Some(dir) = std::env::var_os(CHILD_ENV).map(PathBuf::from) else {
        return;
    };
    let mut h = harness(EditorApp::new(EditorConfig {
        autosave_path: Some(dir.join("autosave.json")),
        ..config()
    }));
    settle(&mut h);
    // An edit: the object moved and scaled, the light turned and dimmed.
    {
        let app = h.state_mut();
        app.edit.placement.center[0] += 23.0;
        app.edit.placement.scale *= 0.8;
        app.edit.light = app
            .edit
            .light
            .with_direction(glam::Vec3::new(-0.6, 0.5, 0.6));
        app.edit.light.strength = 1.3;
    }
    settle(&mut h);
    let t0 = Instant::now();
    while h.state().last_autosaved().map(|p| p.edit) != Some(h.state().edit) {
        h.step();
        std::thread::sleep(Duration::from_millis(20));
        assert!(t0.elapsed() < Duration::from_secs(60), "never autosaved");
    }
    let edit = serde_json::to_string(&h.state().edit).unwrap();
    std::fs::write(dir.join("expected.json.tmp"), edit).unwrap();
    std::fs::rename(dir.join("expected.json.tmp"), dir.join("expected.json")).unwrap();
    // Mid-session until killed.
    loop {
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_killed_editor_is_offered_its_session_and_restores_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "autosave_child_session",
            "--ignored",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, dir.path())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let expected = dir.path().join("expected.json");
    let t0 = Instant::now();
    while !expected.exists() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the child editor exited before it autosaved: {status}");
        }
        assert!(
            t0.elapsed() < Duration::from_secs(300),
            "the child editor never autosaved"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let expected: relight::gui::edit::Edit =
        serde_json::from_str(&std::fs::read_to_string(&expected).unwrap()).unwrap();

    // The next start offers the session; restoring it brings the edit back.
    let autosave = dir.path().join("autosave.json");
    let next = || {
        harness(EditorApp::new(EditorConfig {
            autosave_path: Some(autosave.clone()),
            ..config()
        }))
    };
    let mut h = next();
    settle(&mut h);
    assert!(h.state().recovery_offer().is_some(), "no recovery offered");
    assert_ne!(h.state().edit, expected);
    h.get_by_label("Restore").click();
    settle(&mut h);
    assert!(h.state().recovery_offer().is_none());
    assert!(h.state().is_ready(), "{:?}", h.state().errors());
    assert_eq!(h.state().edit.placement, expected.placement);
    assert_eq!(h.state().edit.light, expected.light);
    // A clean quit leaves nothing to offer.
    h.state_mut().quit();
    let mut h = next();
    settle(&mut h);
    assert!(h.state().recovery_offer().is_none());
    // A corrupt autosave is one line in the status bar, and the editor works.
    std::fs::write(&autosave, "{\"version\": 1, \"saved_at\": ").unwrap();
    let mut h = next();
    settle(&mut h);
    assert!(h.state().is_ready());
    assert!(h.state().recovery_offer().is_none());
    assert!(
        !autosave.exists(),
        "set aside, and nothing saved before an edit"
    );
    let aside = std::fs::read_dir(dir.path())
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .contains(".bad-")
        })
        .count();
    assert_eq!(aside, 1);
    // Discard removes it.
    h.state_mut().edit.light.ambient = 0.77;
    settle(&mut h);
    let t0 = Instant::now();
    while !autosave.exists() {
        h.step();
        std::thread::sleep(Duration::from_millis(20));
        assert!(t0.elapsed() < Duration::from_secs(30), "never autosaved");
    }
    drop(h);
    let mut h = next();
    settle(&mut h);
    assert!(h.state().recovery_offer().is_some());
    h.get_by_label("Discard").click();
    h.step();
    assert!(h.state().recovery_offer().is_none());
    assert!(!autosave.exists());
}

/// Resident memory of this process, bytes (Linux; `None` elsewhere).
/// An editor export and `relight compose` with the same inputs and settings
/// (placement, light and its colours, albedo controls, shadow, stages) give
/// the same composite within one 8-bit code value: the editor runs the
/// library's pipeline, and `--light-from` / `--albedo-edit` read what its
/// layer export records.
#[test]
fn an_editor_export_equals_relight_compose_with_the_same_settings() {
    use relight::export::ExportFormat;
    use relight::gui::session::ExportTarget;
    let dir = tempfile::tempdir().unwrap();
    let (bg, fg) = soak_inputs(dir.path(), 140);
    let mut h = harness(EditorApp::new(EditorConfig {
        background: Some(bg.clone()),
        object: Some(fg.clone()),
        ..config()
    }));
    settle(&mut h);
    assert!(h.state().is_ready(), "{:?}", h.state().errors());
    {
        let app = h.state_mut();
        // Colours of unit luminance, as the editor's colour controls and light records keep them.
        let unit = |c: [f32; 3]| c.map(|v| v / relight::color::luminance(c));
        app.edit.light = LightEdit {
            strength: 0.9,
            ambient: 0.25,
            color: unit([1.2, 0.95, 0.7]),
            ambient_color: unit([0.85, 0.95, 1.2]),
            ..app
                .edit
                .light
                .with_direction(glam::Vec3::new(-0.6, 0.5, 0.6))
        };
        app.edit.albedo.exposure = 0.3;
        app.edit.albedo.saturation = 1.2;
        app.edit.albedo.temperature = -0.5;
        app.edit.placement.center[0] -= 40.0;
    }
    settle(&mut h);
    assert_eq!(h.state().light_origin(), LightOrigin::Set);
    let placement = h.state().edit.placement;
    let ours = dir.path().join("editor.png");
    let layers = dir.path().join("layers");
    h.state_mut().export(ExportTarget::Composite {
        path: ours.clone(),
        format: ExportFormat::Png8,
    });
    settle(&mut h);
    h.state_mut().export(ExportTarget::Layers {
        dir: layers.clone(),
    });
    settle(&mut h);
    assert!(h.state().errors().is_empty(), "{:?}", h.state().errors());

    let cli = dir.path().join("cli.png");
    let at = format!("{},{}", placement.center[0], placement.center[1]);
    let scale = placement.scale.to_string();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_relight"))
        .args(["compose", "--bg"])
        .arg(&bg)
        .arg("--fg")
        .arg(&fg)
        .args(["--at", &at, "--scale", &scale, "--light-from"])
        .arg(layers.join("light.json"))
        .arg("--albedo-edit")
        .arg(layers.join("layers.json"))
        // The editor's test configuration runs the classical stages.
        .args([
            "--model",
            "intrinsic=classical",
            "--model",
            "normals=classical",
            "--model",
            "depth=classical",
            "--reshade",
            "none",
            "--out",
        ])
        .arg(&cli)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let a = image::open(&ours).unwrap().to_rgb8();
    let b = image::open(&cli).unwrap().to_rgb8();
    assert_eq!(a.dimensions(), b.dimensions());
    let (mut worst, mut changed) = (0i32, 0usize);
    let input = image::open(&bg).unwrap().to_rgb8();
    for ((p, q), o) in a.pixels().zip(b.pixels()).zip(input.pixels()) {
        for k in 0..3 {
            worst = worst.max((i32::from(p.0[k]) - i32::from(q.0[k])).abs());
        }
        changed += usize::from(p != o);
    }
    assert!(changed > 1000, "the export relit {changed} pixels");
    assert!(
        worst <= 1,
        "editor and CLI differ by {worst} code values ({} pixels by more than 1)",
        a.pixels()
            .zip(b.pixels())
            .filter(|(p, q)| (0..3).any(|k| p.0[k].abs_diff(q.0[k]) > 1))
            .count()
    );
}

fn resident_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}

/// Writes a 480x320 background and a 160x160 RGBA object (a lit disk) as PNG.
#[allow(clippy::unwrap_used)]
fn soak_inputs(dir: &Path, shade: u8) -> (PathBuf, PathBuf) {
    let bg = image::RgbImage::from_fn(480, 320, |x, y| {
        let f = if y > 200 { 0.6 } else { 0.9 };
        image::Rgb([
            (f * (120.0 + 0.2 * x as f32)) as u8,
            (f * f32::from(shade)) as u8,
            (f * (90.0 + 0.3 * y as f32)) as u8,
        ])
    });
    let fg = image::RgbaImage::from_fn(160, 160, |x, y| {
        let (dx, dy) = (x as f32 - 80.0, y as f32 - 80.0);
        let r = (dx * dx + dy * dy).sqrt();
        let lit = (1.0 - (dx + dy) / 200.0).clamp(0.2, 1.0);
        let a = ((70.0 - r) * 0.5).clamp(0.0, 1.0);
        image::Rgba([
            (220.0 * lit) as u8,
            (140.0 * lit) as u8,
            (60.0 * lit) as u8,
            (255.0 * a) as u8,
        ])
    });
    let (b, f) = (
        dir.join(format!("bg{shade}.png")),
        dir.join(format!("fg{shade}.png")),
    );
    bg.save(&b).unwrap();
    fg.save(&f).unwrap();
    (b, f)
}

/// A 1,000-edit session: light, sliders, moves and scales, undo/redo, the
/// network switch, albedo controls, other inputs every 100 edits and an
/// export every 100. No panic, no error, a bounded history; prints resident
/// memory after warm-up and at the end (growth <= 10%), the longest UI pass
/// and the wall time. Slow in debug builds: README "Soak test" gives the
/// release command.
#[test]
#[ignore = "a long soak: cargo test --release --test gui soak -- --ignored --nocapture"]
fn soak_a_thousand_edits() {
    use relight::export::ExportFormat;
    use relight::gui::session::{ExportTarget, Source};
    let dir = tempfile::tempdir().unwrap();
    let inputs = [soak_inputs(dir.path(), 140), soak_inputs(dir.path(), 90)];
    let t_start = Instant::now();
    let mut h = harness(EditorApp::new(EditorConfig {
        background: Some(inputs[0].0.clone()),
        object: Some(inputs[0].1.clone()),
        ..config()
    }));
    settle(&mut h);
    assert!(h.state().is_ready(), "{:?}", h.state().errors());
    // The harness draws once per edit, as the editor's painter does every
    // frame: its lazy renderer otherwise keeps every partial texture update
    // it was never asked to draw, and a started wgpu renderer queues the
    // uploads until a submit, so resident memory would measure that pile.
    h.render().unwrap();
    let (mut longest, mut warm_rss, mut frames) = (Duration::ZERO, None, 0usize);
    let mut rss_series: Vec<f64> = Vec::new();
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng % 10_000) as f32 / 10_000.0
    };
    const EDITS: usize = 1000;
    for i in 0..EDITS {
        let r = next();
        let moves_object = {
            let app = h.state_mut();
            match i % 10 {
                0 | 1 => {
                    let d = glam::Vec3::new(2.0 * r - 1.0, 0.3 + 0.6 * next(), 0.4 + 0.5 * next());
                    app.edit.light = app.edit.light.with_direction(d);
                    false
                }
                2 => {
                    app.edit.light.ambient = 0.05 + 0.6 * r;
                    false
                }
                3 => {
                    app.edit.light.strength = 0.2 + 1.5 * r;
                    false
                }
                4 => {
                    app.edit.placement.center[0] += 30.0 * (r - 0.5);
                    app.edit.placement.center[1] += 20.0 * (next() - 0.5);
                    true
                }
                5 => {
                    app.edit.placement.scale =
                        (app.edit.placement.scale * (0.85 + 0.3 * r)).clamp(0.2, 2.0);
                    true
                }
                6 => {
                    app.undo();
                    true
                }
                7 => {
                    app.redo();
                    true
                }
                8 => {
                    app.edit.reshading = !app.edit.reshading;
                    false
                }
                _ => {
                    app.edit.albedo.exposure = r - 0.5;
                    app.edit.albedo.saturation = 0.5 + next();
                    app.edit.albedo.auto = next() > 0.3;
                    false
                }
            }
        };
        if i % 100 == 50 {
            let (bg, fg) = inputs[(i / 100) % 2].clone();
            let app = h.state_mut();
            if (i / 100) % 2 == 0 {
                app.open_background(Source::File {
                    path: bg,
                    mask: None,
                });
            } else {
                app.open_object(Source::File {
                    path: fg,
                    mask: None,
                });
            }
        }
        if i % 100 == 99 {
            let path = dir.path().join(format!("export{i}.png"));
            h.state_mut().export(ExportTarget::Composite {
                path: path.clone(),
                format: ExportFormat::Png8,
            });
            settle(&mut h);
            assert!(path.is_file(), "edit {i}: no export");
        }
        // A few frames per edit (a gesture's worth); the placement settles.
        for _ in 0..3 {
            let t = Instant::now();
            h.step();
            let dt = t.elapsed();
            frames += 1;
            if i >= 100 {
                longest = longest.max(dt);
            }
        }
        if moves_object || i % 100 == 50 {
            settle(&mut h);
        }
        h.render().unwrap();
        let app = h.state();
        assert!(app.errors().is_empty(), "edit {i}: {:?}", app.errors());
        assert!(
            app.undo_len() <= relight::gui::history::MAX_STEPS,
            "edit {i}: history {}",
            app.undo_len()
        );
        if i % 100 == 99 {
            settle(&mut h);
            let r = resident_bytes();
            rss_series.push(r.map_or(0.0, |b| b as f64 / 1e6));
            if i == 99 {
                warm_rss = r;
            }
        }
    }
    settle(&mut h);
    assert!(h.state().is_ready(), "{:?}", h.state().errors());
    let end_rss = resident_bytes();
    let wall = t_start.elapsed();
    let mb = |b: Option<u64>| b.map_or("n/a".to_owned(), |b| format!("{:.1} MB", b as f64 / 1e6));
    eprintln!(
        "soak: {EDITS} edits, {frames} frames, wall {:.1} s; resident after warm-up (100 edits) {}, at the end {}; longest UI pass after warm-up {:.1} ms",
        wall.as_secs_f64(),
        mb(warm_rss),
        mb(end_rss),
        longest.as_secs_f64() * 1e3
    );
    eprintln!("soak: resident MB every 100 edits: {rss_series:.1?}");
    if let (Some(w), Some(e)) = (warm_rss, end_rss) {
        assert!(
            e as f64 <= w as f64 * 1.10,
            "resident memory grew {:.1}% ({} -> {})",
            (e as f64 / w as f64 - 1.0) * 100.0,
            mb(warm_rss),
            mb(end_rss)
        );
    }
}

/// "Photo detail" (the fine-shading share) analyses the object again with
/// the new share, changes only the object, and one undo brings back the
/// decomposition's default.
#[test]
fn photo_detail_analyses_the_object_again_and_undo_restores_it() {
    let mut h = demo_harness();
    assert_eq!(h.state().analysed_fine_shading(), Some(None));
    h.key_press(Key::Num1);
    settle(&mut h);
    let pane = h.get_by_label("Composite pane").rect();
    let before = crop(&h.render().unwrap(), pane, 1.0);
    h.state_mut().edit.fine_shading = Some(1.0);
    settle(&mut h);
    assert_eq!(h.state().analysed_fine_shading(), Some(Some(1.0)));
    let after = crop(&h.render().unwrap(), pane, 1.0);
    assert!(
        before != after,
        "the full share changed nothing on the demo ball"
    );
    undo(&mut h);
    settle(&mut h);
    assert_eq!(h.state().edit.fine_shading, None);
    assert_eq!(h.state().analysed_fine_shading(), Some(None));
}
