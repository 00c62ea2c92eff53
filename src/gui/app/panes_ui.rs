//! The layer panes: layout, drawing, and the drags in the composite pane (object, pan, shadow tool).

#[allow(clippy::wildcard_imports)]
use super::*;

impl EditorApp {
    pub(super) fn panes_ui(&mut self, ui: &mut egui::Ui) {
        let area = ui.available_rect_before_wrap();
        ui.allocate_rect(area, Sense::hover());
        let Some(scene) = self.scene.clone() else {
            opening_indicator(ui, area);
            return;
        };
        let size = {
            let [w, h] = scene.display_size();
            Vec2::new(w as f32, h as f32)
        };
        let layers: Vec<(Layer, ERect)> = match self.maximised {
            Some(l) => vec![(l, area)],
            None => Layer::GRID
                .into_iter()
                .zip(grid_rects(area, size))
                .collect(),
        };
        self.composite_at = None;
        let mut scale = 0.0f32;
        for (layer, rect) in layers {
            scale = scale.max(self.pane_ui(ui, layer, rect.shrink(2.0), size, &scene));
        }
        // Physical pixels per display pixel: the live preview's scale while dragging.
        self.pane_scale = scale * ui.ctx().pixels_per_point();
    }

    /// Draws one pane and handles its input; returns its scale (points per display pixel).
    pub(super) fn pane_ui(
        &mut self,
        ui: &mut egui::Ui,
        layer: Layer,
        rect: ERect,
        size: Vec2,
        scene: &Arc<SceneData>,
    ) -> f32 {
        let id = ui.scope_id().with(("pane", layer));
        let resp = ui.interact(rect, id, Sense::click_and_drag());
        resp.widget_info(|| {
            egui::WidgetInfo::labeled(egui::Role::Image, true, format!("{} pane", layer.name()))
        });
        let at = self.view.place(rect, size);
        if layer == Layer::Composite {
            self.composite_at = Some(at);
        }
        let painter = ui.painter_at(rect);
        // The pane's grey only where the image is not: a software
        // rasteriser shades every pixel of every shape, so nothing is drawn
        // twice (the fill under the image was a million pixels a frame).
        fill_around(&painter, rect, at.image_rect(), Color32::from_gray(24));
        let uv = ERect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
        let compare =
            ui.input(|i| i.key_down(commands::COMPARE)) && !ui.ctx().egui_wants_keyboard_input();
        let object_moved = self.object.is_some()
            && self.placed.as_ref().map(|p| p.placement) != Some(self.edit.placement);
        let mut footprint = None;
        if let Some(o) = &self.object {
            let dp = display_placement(self.edit.placement, scene.scale);
            let (x0, y0, w, h) = dp.footprint(o.linear.width, o.linear.height);
            let r = ERect::from_min_size(
                at.to_screen(Vec2::new(x0 as f32, y0 as f32)),
                Vec2::new(w as f32, h as f32) * at.scale,
            );
            footprint = Some(r);
        }
        let shown_layer = if layer == Layer::Composite && compare {
            Layer::Original
        } else {
            layer
        };
        if layer == Layer::Composite && object_moved && !compare {
            if let Some(t) = self.textures.get(ui.ctx(), TextureKey::Background) {
                painter.image(t.id(), at.image_rect(), uv, Color32::WHITE);
            }
            if let (Some(t), Some(r)) = (&self.fg_texture, footprint) {
                painter.image(t.id(), r, uv, Color32::WHITE);
            }
        } else if let Some(tid) = self
            .textures
            .get(ui.ctx(), TextureKey::Layer(shown_layer))
            .map(TextureHandle::id)
        {
            // A drag frame's preview over the layer's region (opaque): drawn
            // by the GPU, or the CPU's pane-scale image; the layer's texture
            // around it.
            let mut hole = None;
            if let Some(r) = self.overlay_region {
                let min = at.to_screen(Vec2::new(r.x as f32, r.y as f32));
                let size = Vec2::new(r.width as f32, r.height as f32) * at.scale;
                let screen = ERect::from_min_size(min, size);
                let gpu = self
                    .gpu_frame
                    .as_ref()
                    .and_then(|f| gpu_layer(shown_layer, f.refined.is_some()).map(|l| (f, l)));
                if let Some((frame, l)) = gpu {
                    painter.add(gpu_preview::pane_shape(frame, l, layer as usize, screen));
                    hole = Some(screen);
                } else if let Some(o) = self.overlays.get(&shown_layer) {
                    painter.image(o.id(), screen, uv, Color32::WHITE);
                    hole = Some(screen);
                }
            }
            image_around(&painter, tid, at.image_rect(), hole);
        }
        // Title.
        let title = if shown_layer != layer {
            "Original (B held)"
        } else {
            layer.name()
        };
        let galley_pos = rect.left_top() + Vec2::new(6.0, 4.0);
        painter.rect_filled(
            ERect::from_min_size(
                galley_pos - Vec2::new(3.0, 1.0),
                Vec2::new(8.0 * title.len() as f32 + 8.0, 18.0),
            ),
            3.0,
            Color32::from_black_alpha(150),
        );
        painter.text(
            galley_pos,
            egui::Align2::LEFT_TOP,
            title,
            egui::FontId::proportional(14.0),
            Color32::WHITE,
        );
        if layer == Layer::Composite && (self.jobs.is_running(JobKind::Place) || object_moved) {
            painter.text(
                rect.right_top() + Vec2::new(-8.0, 6.0),
                egui::Align2::RIGHT_TOP,
                "preview (naive paste) - analysing…",
                egui::FontId::proportional(13.0),
                Color32::from_rgb(255, 210, 120),
            );
        }
        if layer == Layer::Composite && self.shadow_tool && !object_moved {
            self.shadow_tool_overlay(&painter, &at, resp.interact_pointer_pos());
        }
        // Interaction.
        if resp.double_clicked() {
            self.maximised = if self.maximised.is_some() {
                None
            } else {
                Some(layer)
            };
        }
        let space = ui.input(|i| i.key_down(Key::Space));
        if resp.drag_started() {
            let middle = ui.input(|i| i.pointer.middle_down());
            let on_object = layer == Layer::Composite
                && !space
                && !middle
                && footprint
                    .zip(resp.interact_pointer_pos())
                    .is_some_and(|(r, p)| r.contains(p));
            let shadow_tool = layer == Layer::Composite
                && self.shadow_tool
                && !space
                && !middle
                && !object_moved
                && self.placed.as_ref().is_some_and(|p| p.shadow.is_ok());
            self.drag = Some(if shadow_tool {
                DragMode::Shadow
            } else if on_object {
                DragMode::Object
            } else {
                DragMode::Pan
            });
        }
        if resp.dragged() {
            let delta = resp.drag_delta();
            match self.drag {
                Some(DragMode::Object) if layer == Layer::Composite => {
                    let s = at.scale * scene.scale;
                    self.edit.placement.center[0] += delta.x / s;
                    self.edit.placement.center[1] += delta.y / s;
                    self.last_placement_input = Some(Instant::now());
                }
                Some(DragMode::Pan) => self.view.pan(delta, &at),
                Some(DragMode::Shadow) if layer == Layer::Composite => {
                    if let Some(pos) = resp.interact_pointer_pos() {
                        self.drag_shadow_tip(at.to_image(pos));
                    }
                }
                _ => {}
            }
        }
        if resp.drag_stopped() {
            self.drag = None;
        }
        if resp.hovered() {
            let (scroll, zoom, pos) = ui.input(|i| {
                (
                    i.smooth_scroll_delta.y,
                    i.zoom_delta(),
                    i.pointer.hover_pos(),
                )
            });
            if let Some(p) = pos {
                let over_object =
                    layer == Layer::Composite && footprint.is_some_and(|r| r.contains(p));
                if scroll != 0.0 && over_object {
                    let f = (scroll * 0.0015).exp();
                    self.edit.placement.scale = (self.edit.placement.scale * f).clamp(0.01, 8.0);
                    self.last_placement_input = Some(Instant::now());
                } else {
                    let f = (scroll * 0.0015).exp() * zoom;
                    if (f - 1.0).abs() > 1e-4 {
                        self.view.zoom_at(f, p, &at);
                    }
                }
            }
        }
        at.scale
    }

    /// Sets the light's direction so the shadow of the object's top falls at
    /// `tip` (display pixels): azimuth from the direction foot -> tip,
    /// elevation from its length against the object's height.
    pub(super) fn drag_shadow_tip(&mut self, tip: Vec2) {
        let Some(g) = self.placed.as_ref().and_then(|p| p.shadow.as_ref().ok()) else {
            return;
        };
        let foot = g.caster.foot();
        let offset = glam::Vec2::new(tip.x, tip.y) - foot;
        if let Some(l) = shadow::light_from_shadow(g.ground.normal, offset, g.caster.height()) {
            self.edit.light = self.edit.light.with_direction(l);
        }
    }

    /// The shadow tool's marks: the object's foot, and while dragging the line to the tip.
    pub(super) fn shadow_tool_overlay(
        &self,
        painter: &egui::Painter,
        at: &Placement2d,
        pointer: Option<Pos2>,
    ) {
        let Some(foot) = self.shadow_foot_screen() else {
            return;
        };
        let colour = Color32::from_rgb(255, 200, 60);
        painter.circle_stroke(foot, 6.0, egui::Stroke::new(2.0, colour));
        if let (Some(DragMode::Shadow), Some(p)) = (self.drag, pointer) {
            painter.line_segment([foot, p], egui::Stroke::new(2.0, colour));
            painter.circle_filled(p, 4.0, colour);
        } else if let Some(g) = self.placed.as_ref().and_then(|p| p.shadow.as_ref().ok()) {
            // Where the top's shadow falls now.
            let s = shadow::shadow_step(self.edit.light.light().unit_direction(), g.ground.normal);
            let f = g.caster.foot() + s * g.caster.height();
            let tip = at.to_screen(Vec2::new(f.x, f.y));
            painter.line_segment(
                [foot, tip],
                egui::Stroke::new(1.0, colour.gamma_multiply(0.6)),
            );
        }
    }
}

/// `outer` less `hole`: up to four bands (above, below, left, right of
/// the hole's part inside `outer`), or `outer` itself when they do not meet.
fn bands(outer: ERect, hole: Option<ERect>) -> Vec<ERect> {
    let Some(h) = hole.map(|h| h.intersect(outer)).filter(|h| h.is_positive()) else {
        return vec![outer];
    };
    [
        ERect::from_min_max(outer.min, Pos2::new(outer.max.x, h.min.y)),
        ERect::from_min_max(Pos2::new(outer.min.x, h.max.y), outer.max),
        ERect::from_min_max(Pos2::new(outer.min.x, h.min.y), Pos2::new(h.min.x, h.max.y)),
        ERect::from_min_max(Pos2::new(h.max.x, h.min.y), Pos2::new(outer.max.x, h.max.y)),
    ]
    .into_iter()
    .filter(|r| r.is_positive())
    .collect()
}

/// Fills `rect` but for `image` with `color`, as one mesh (no anti-aliased
/// edge to blend into the image's border).
fn fill_around(painter: &egui::Painter, rect: ERect, image: ERect, color: Color32) {
    let mut mesh = egui::Mesh::default();
    for b in bands(rect, Some(image)) {
        mesh.add_colored_rect(b, color);
    }
    if !mesh.is_empty() {
        painter.add(egui::Shape::mesh(mesh));
    }
}

/// Draws texture `id` over `image` but for `hole`, each band with its part
/// of the texture, so each pixel samples what the whole image would give.
fn image_around(painter: &egui::Painter, id: egui::TextureId, image: ERect, hole: Option<ERect>) {
    let size = image.size();
    if size.x <= 0.0 || size.y <= 0.0 {
        return;
    }
    let mut mesh = egui::Mesh::with_texture(id);
    for b in bands(image, hole) {
        let uv = ERect::from_min_max(
            ((b.min - image.min) / size).to_pos2(),
            ((b.max - image.min) / size).to_pos2(),
        );
        mesh.add_rect_with_uv(b, uv, Color32::WHITE);
    }
    painter.add(egui::Shape::mesh(mesh));
}

/// What the GPU preview draws in a pane of `layer` (`None`: the light does
/// not change it, or the refined shading is not there yet).
fn gpu_layer(layer: Layer, has_refined: bool) -> Option<GpuLayer> {
    match layer {
        Layer::Composite => Some(GpuLayer::Composite),
        Layer::Shading => Some(GpuLayer::Shading),
        Layer::Refined if has_refined => Some(GpuLayer::Shading),
        Layer::Lambertian => Some(GpuLayer::Lambertian),
        Layer::Shadow => Some(GpuLayer::Shadow),
        _ => None,
    }
}

/// A spinner for the opening that moves 8 times a second instead of every
/// frame (egui's `Spinner` asks for a frame each frame): under a software
/// rasteriser each frame costs the decoding and analysis it waits for.
fn opening_indicator(ui: &egui::Ui, area: ERect) {
    const STEPS: f64 = 8.0;
    let t = ui.input(|i| i.time);
    let start = (t * STEPS).floor() / STEPS * std::f64::consts::TAU;
    let (center, radius) = (area.center(), 20.0);
    let points: Vec<Pos2> = (0..=24)
        .map(|i| {
            let a = start + f64::from(i) / 24.0 * 1.5 * std::f64::consts::PI;
            center + radius * Vec2::new(a.cos() as f32, a.sin() as f32)
        })
        .collect();
    ui.painter().add(egui::Shape::line(
        points,
        egui::Stroke::new(3.0, ui.visuals().strong_text_color()),
    ));
    ui.ctx()
        .request_repaint_after(std::time::Duration::from_secs_f64(1.0 / STEPS));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area(rs: &[ERect]) -> f32 {
        rs.iter().map(|r| r.area()).sum()
    }

    #[test]
    fn bands_cover_the_rect_but_the_hole_once() {
        let outer = ERect::from_min_max(Pos2::new(0.0, 0.0), Pos2::new(100.0, 60.0));
        let hole = ERect::from_min_max(Pos2::new(20.5, 10.25), Pos2::new(70.0, 45.0));
        let b = bands(outer, Some(hole));
        assert_eq!(b.len(), 4);
        assert!((area(&b) - (outer.area() - hole.area())).abs() < 1e-3);
        for (i, x) in b.iter().enumerate() {
            assert!(outer.contains_rect(*x));
            assert!(
                !x.intersects(hole.shrink(1e-3)),
                "band {i} overlaps the hole"
            );
            for y in &b[i + 1..] {
                assert!(x.intersect(*y).area() <= 0.0, "bands overlap");
            }
        }
    }

    #[test]
    fn a_hole_outside_leaves_the_rect_and_one_over_it_leaves_nothing() {
        let outer = ERect::from_min_max(Pos2::new(0.0, 0.0), Pos2::new(10.0, 10.0));
        let away = ERect::from_min_max(Pos2::new(20.0, 0.0), Pos2::new(30.0, 10.0));
        assert_eq!(bands(outer, Some(away)), vec![outer]);
        assert_eq!(bands(outer, None), vec![outer]);
        assert!(bands(outer, Some(outer.expand(5.0))).is_empty());
        // A hole over one edge leaves three bands, still exact.
        let edge = ERect::from_min_max(Pos2::new(-5.0, 2.0), Pos2::new(4.0, 8.0));
        let b = bands(outer, Some(edge));
        assert_eq!(b.len(), 3);
        assert!((area(&b) - (100.0 - 4.0 * 6.0)).abs() < 1e-4);
    }
}
