//! The live preview: re-shading requests, the cached albedo and the per-frame update of the crop's textures.

#[allow(clippy::wildcard_imports)]
use super::*;

impl EditorApp {
    /// Sends the re-shading worker the current edit when it changed.
    pub(super) fn schedule_reshade(&mut self) {
        // A refinement waiting to be shown is what the worker answers for next.
        let Some(p) = self.refining.as_ref().or(self.placed.as_ref()) else {
            return;
        };
        let key = self.reshade_key(p.id);
        if self.last_request == Some(key) {
            return;
        }
        self.last_request = Some(key);
        let object = p.analysis.clone();
        let (id, light, origin, albedo, reshading) = key;
        self.reshade.request(|generation| ReshadeRequest {
            generation,
            object_id: id,
            object,
            light,
            origin,
            albedo,
            reshading,
        });
    }

    pub(super) fn upload_albedo(&mut self) {
        let (Some(p), Some(scene), Some((id, _, alb))) = (&self.placed, &self.scene, &self.albedo)
        else {
            return;
        };
        if *id != p.id {
            return;
        }
        let rect = p.analysis.rect;
        let Some(base) = scene.images.get(&Layer::HarmonizedAlbedo) else {
            return;
        };
        let block = session::blend_over(
            base,
            rect,
            &rgb_image(&alb.harmonized, &self.lut),
            &p.analysis.mask,
        );
        if let Some(t) = self.textures.get_mut(&Layer::HarmonizedAlbedo) {
            t.set_partial([rect.x, rect.y], block, texture_options());
        }
        self.mark_dirty(rect);
    }

    /// Drops the pane-scale preview images (the layer textures are current).
    pub(super) fn clear_overlays(&mut self) {
        self.overlays.clear();
        self.overlay_region = None;
    }

    /// The fast path: recomputes and uploads the object's crop when the light,
    /// the albedo or the refined shading changed. `live` (a drag in
    /// progress): at the panes' scale, as overlay images over the layer
    /// textures; else, or once the drag ends, at display resolution into the
    /// layer textures themselves.
    pub(super) fn update_preview(&mut self, ctx: &egui::Context, live: bool) {
        let (Some(p), Some(scene)) = (&self.placed, &self.scene) else {
            return;
        };
        let refined = self.refined.as_ref().filter(|r| {
            r.object_id == p.id
                && r.light == self.edit.light
                && r.origin == self.light_origin()
                && r.reshading == self.edit.reshading
        });
        let albedo = self.albedo.as_ref().filter(|a| a.0 == p.id);
        let key = ShownKey {
            object_id: p.id,
            light: self.edit.light,
            albedo_gen: albedo.map_or(0, |a| a.1),
            refined_gen: refined.map_or(0, |r| r.generation),
            shadow: self.edit.shadow,
        };
        // Below ~0.9 of the display resolution a pane-scale pass pays.
        let scale = if live && self.pane_scale < 0.9 {
            self.pane_scale.max(0.05)
        } else {
            1.0
        };
        let scaled = scale < 1.0;
        if self.shown == Some(key) && (self.shown_full || scaled) {
            return;
        }
        let t0 = Instant::now();
        let harmonized = albedo.map_or(&p.analysis.intrinsic.albedo, |a| &a.2.harmonized);
        // The shadow from the same library code as the export, on a grid
        // that shrinks with the preview's scale.
        let grid = ((PREVIEW_SHADOW_GRID as f32 * scale.max(0.5)) as usize).max(64);
        let shadow = p.shadow.as_ref().ok().and_then(|g| {
            shadow::cast(
                &g.caster,
                &g.ground,
                &self.edit.light.light(),
                self.edit.light.colors(),
                self.edit.shadow,
                (scene.display.width(), scene.display.height()),
                grid,
            )
        });
        // What changes: the crop, the shadow now, and the shadow the layer
        // textures still show (drawn over by the overlay, or rewritten).
        let mut region = p.analysis.rect;
        for r in shadow
            .as_ref()
            .map(|s| s.extent)
            .into_iter()
            .chain(self.shadow_rect)
        {
            region = union(region, r);
        }
        let (Some(base_c), Some(base_s)) = (
            scene.images.get(&Layer::Original),
            scene.images.get(&Layer::Shading),
        ) else {
            return;
        };
        let base = render::RegionBase {
            composite: base_c,
            shading: base_s,
        };
        let imgs = if scaled {
            let inputs = render::PreviewInputs {
                object: &p.analysis,
                light: &self.edit.light,
                harmonized,
                refined: refined.map(|r| r.shading.as_ref()),
                shading_gain: p.shading_gain,
            };
            render::preview_scaled(region, scale, &inputs, &base, shadow.as_ref(), &self.lut)
        } else {
            let px = render::preview(
                &p.analysis,
                &self.edit.light,
                harmonized,
                refined.map(|r| r.shading.as_ref()),
                p.shading_gain,
                &self.lut,
            );
            render::preview_region(
                region,
                &px,
                &p.analysis.mask,
                &base,
                shadow.as_ref(),
                &self.lut,
            )
        };
        let opts = texture_options();
        let has_refined = refined.is_some();
        let mut layers = vec![
            (Layer::Composite, imgs.composite),
            (Layer::Lambertian, imgs.lambertian),
            (Layer::Shadow, imgs.shadow),
        ];
        if has_refined {
            layers.push((Layer::Refined, imgs.shading.clone()));
        }
        layers.push((Layer::Shading, imgs.shading));
        if scaled {
            if !has_refined {
                self.overlays.remove(&Layer::Refined);
            }
            for (layer, img) in layers {
                match self.overlays.get_mut(&layer) {
                    Some(t) => t.set(img, opts),
                    None => {
                        let name = format!("{}-live", layer.texture_name());
                        self.overlays
                            .insert(layer, ctx.load_texture(name, img, opts));
                    }
                }
            }
            self.overlay_region = Some(region);
            // Redrawn at display resolution once the drag ends.
            ctx.request_repaint();
        } else {
            let at = [region.x, region.y];
            for (layer, img) in layers {
                if let Some(t) = self.textures.get_mut(&layer) {
                    t.set_partial(at, img, opts);
                }
            }
            self.shadow_rect = shadow.map(|s| s.extent);
            self.mark_dirty(region);
            self.clear_overlays();
        }
        self.shown = Some(key);
        self.shown_full = !scaled;
        self.stats.preview_scale = scale;
        self.stats.preview_times.push(t0.elapsed());
        if self.stats.preview_times.len() > 10_000 {
            self.stats.preview_times.drain(..5_000);
        }
        if has_refined {
            self.stats.refined_shown = Some((key.refined_gen, Instant::now()));
        }
    }
}
