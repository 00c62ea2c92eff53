//! The live preview: re-shading requests, the cached albedo and the per-frame update of the crop's textures.

#[allow(clippy::wildcard_imports)]
use super::*;
use crate::shadow::ShadowLayer;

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
        self.textures.write(
            TextureKey::Layer(Layer::HarmonizedAlbedo),
            [rect.x, rect.y],
            block,
        );
        self.mark_dirty(rect);
    }

    /// Drops the pane-scale preview images (the layer textures are current).
    pub(super) fn clear_overlays(&mut self) {
        self.overlays.clear();
        self.overlay_region = None;
        self.gpu_frame = None;
    }

    /// What the live preview would show now, owned (`None`: nothing placed).
    fn preview_job(&self) -> Option<PreviewJob> {
        let (p, scene) = (self.placed.as_ref()?, self.scene.as_ref()?);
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
        PreviewJob::new(
            key,
            p,
            scene,
            albedo.map(|a| Arc::clone(&a.2)),
            refined.map(|r| Arc::clone(&r.shading)),
            self.shadow_rect,
        )
    }

    /// The fast path: when the light, the albedo or the refined shading
    /// changed, the object's region is recomputed at the panes' scale and
    /// drawn over the layer textures (a few ms), and, unless a drag is in
    /// progress (`live`), recomputed at display resolution off the UI
    /// thread and written into the layer textures when it lands. Zoomed in
    /// (the panes at >= 0.9 of the display resolution) the display pass
    /// runs here directly.
    pub(super) fn update_preview(&mut self, ctx: &egui::Context, live: bool) {
        // A finished shadow cast is collected every frame, whatever else
        // happens (an unread one would keep the editor busy).
        self.shadow_cast.poll(self.placed.as_ref().map(|p| p.id));
        let Some(job) = self.preview_job() else {
            self.shadow_stale = false;
            return;
        };
        let key = job.key;
        if let Some((k, rx)) = &self.display_pass {
            match rx.try_recv() {
                Ok(out) => {
                    let current = *k == key;
                    self.display_pass = None;
                    if current {
                        if out.scale < 1.0 {
                            // A new placement's first pass at the panes'
                            // scale; the display pass follows next frame.
                            self.show_pane_pass(ctx, out);
                            self.shown_full = false;
                            ctx.request_repaint();
                        } else {
                            self.show_display_pass(out);
                        }
                        self.shown = Some(key);
                        self.shadow_stale = false;
                        return;
                    }
                }
                Err(std::sync::mpsc::TryRecvError::Empty) => {}
                Err(std::sync::mpsc::TryRecvError::Disconnected) => self.display_pass = None,
            }
        }
        // The frame shown has an older light's shadow and the cast for this
        // one has landed: draw again.
        let shadow_landed = self.shadow_stale && !self.shadow_cast.casting();
        // A pane switched to a layer the last pane-scale pass left out.
        let want = self.preview_layers();
        let covered = self.shown_full || self.gpu_target.is_some() || self.overlays_cover(want);
        if self.shown == Some(key) && !shadow_landed && covered {
            if !self.shown_full && !live && self.display_pass.is_none() {
                self.spawn_display_pass(job);
            }
            return;
        }
        let t0 = Instant::now();
        if let Some(target) = self.gpu_target {
            // The panes draw the region in a shader; this frame only hands
            // the inputs over, with the newest shadow cast off this thread
            // (until the one for this light lands, the last one cast).
            let (shadow, fresh) = self.drag_shadow(&job);
            let frame = job.gpu_frame(shadow, target);
            self.overlays.clear();
            self.overlay_region = Some(frame.region);
            self.gpu_frame = Some(Arc::new(frame));
            self.shown_full = false;
            let has_refined = job.refined.is_some();
            if !self.display_pass.as_ref().is_some_and(|(k, _)| *k == key) {
                self.display_pass = None;
                if !live {
                    self.spawn_display_pass(job);
                }
            }
            self.stats.preview_gpu = true;
            // Drawn again when the shadow for this light lands.
            self.shadow_stale = !fresh;
            self.shown_update(key, t0, has_refined);
            return;
        }
        self.stats.preview_gpu = false;
        let scale = self.cpu_preview_scale();
        // A placement that just landed (not a light edit): its first pass
        // was made by its analysis job, or, if the edit changed since, runs
        // on the thread pool like the display pass. On the UI thread it took
        // 50-65 ms beside the refinement and the re-shade starting up.
        let new_object = self.shown.map(|k| k.object_id) != Some(key.object_id);
        let first = self
            .first_preview
            .take()
            .filter(|f| new_object && f.key == key && f.out.scale == scale);
        let out = match first {
            Some(first) => first.out,
            None if new_object && !live => {
                if !self.display_pass.as_ref().is_some_and(|(k, _)| *k == key) {
                    self.spawn_pass(job, scale);
                }
                return;
            }
            None => {
                let (shadow, fresh) = self.drag_shadow(&job);
                self.shadow_stale = !fresh;
                let pass = || job.run_with(scale, &self.lut, want, shadow.as_deref());
                match &self.preview_pool {
                    Some(pool) => pool.install(pass),
                    None => pass(),
                }
            }
        };
        let has_refined = out.has_refined;
        if scale < 1.0 {
            self.show_pane_pass(ctx, out);
            self.shown_full = false;
            // Any display pass in flight is for an older edit.
            self.display_pass = None;
            if !live {
                self.spawn_display_pass(job);
            }
            self.stats.preview_scale = scale;
        } else {
            self.display_pass = None;
            self.show_display_pass(out);
        }
        self.shown_update(key, t0, has_refined);
    }

    /// Marks `key` as shown by an update that began at `t0`, and keeps its timings.
    fn shown_update(&mut self, key: ShownKey, t0: Instant, has_refined: bool) {
        self.shown = Some(key);
        self.stats.preview_times.push(t0.elapsed());
        if self.stats.preview_times.len() > 10_000 {
            self.stats.preview_times.drain(..5_000);
        }
        if has_refined {
            self.stats.refined_shown = Some((key.refined_gen, Instant::now()));
        }
    }

    /// The shadow a drag frame draws for `job` (GPU panes and the CPU's
    /// pane-scale pass alike), and whether it is the one for its light:
    /// casts run on the thread pool, one at a time, for the newest light;
    /// until it lands, the last cast for the same object (the first for an
    /// object is cast here). On the UI thread the cast was 2-6 ms of a CPU
    /// drag frame's 10-15 (`--bench-drag`, 2026-12-22).
    fn drag_shadow(&mut self, job: &PreviewJob) -> (Option<Arc<ShadowLayer>>, bool) {
        let Some(geometry) = job.shadow.clone() else {
            self.shadow_cast = ShadowCast::default();
            return (None, true);
        };
        let want = ShadowKey {
            object_id: job.key.object_id,
            light: job.key.light,
            settings: job.key.shadow,
            grid: shadow_grid(self.pane_scale.clamp(0.05, 1.0)),
        };
        let cast = &mut self.shadow_cast;
        cast.poll(Some(want.object_id));
        match &cast.ready {
            Some((k, s)) if *k == want => return (s.clone(), true),
            Some((k, _)) if k.object_id == want.object_id => {}
            _ => {
                // Nothing cast for this object yet: cast here once, so the
                // shadow does not blink out on a drag's first frame.
                let s = cast_preview_shadow(
                    &geometry,
                    &want.light,
                    want.settings,
                    job.display,
                    want.grid,
                )
                .map(Arc::new);
                cast.ready = Some((want, s.clone()));
                return (s, true);
            }
        }
        if cast.in_flight.is_none() {
            let (tx, rx) = std::sync::mpsc::channel();
            let repaint = self.repaint.clone();
            let display = job.display;
            cast.in_flight = Some((want, rx));
            rayon::spawn(move || {
                let s =
                    cast_preview_shadow(&geometry, &want.light, want.settings, display, want.grid);
                let _ = tx.send(s);
                repaint.request();
            });
        }
        (cast.ready.as_ref().and_then(|(_, s)| s.clone()), false)
    }

    /// The preview images the panes on screen show: the composite and the
    /// shading in the 2x2 grid, a maximised pane's own (the refined pane
    /// shows the shading image).
    pub(super) fn preview_layers(&self) -> PreviewLayers {
        let panes: &[Layer] = match &self.maximised {
            Some(l) => std::slice::from_ref(l),
            None => &Layer::GRID,
        };
        preview_layers_of(panes)
    }

    /// Whether the pane-scale images in `overlays` include every `want`ed
    /// one (a pass's overlays are exactly the images it computed).
    fn overlays_cover(&self, want: PreviewLayers) -> bool {
        preview_layers_of(self.overlays.keys()).covers(want)
    }

    /// The scale of the CPU preview's pass: the panes' (1 when they show
    /// the display resolution or nearly).
    pub(super) fn cpu_preview_scale(&self) -> f32 {
        if self.pane_scale < 0.9 {
            self.pane_scale.max(0.05)
        } else {
            1.0
        }
    }

    /// Runs `job` at display resolution on the thread pool; the result is
    /// shown by [`Self::update_preview`] if the edit is still the same.
    fn spawn_display_pass(&mut self, job: PreviewJob) {
        self.spawn_pass(job, 1.0);
    }

    /// Runs `job` at `scale` on the thread pool (the result lands in
    /// [`Self::update_preview`], shown if the edit is still the same).
    fn spawn_pass(&mut self, job: PreviewJob, scale: f32) {
        let (tx, rx) = std::sync::mpsc::channel();
        let lut = self.lut.clone();
        let repaint = self.ctx_clone();
        self.display_pass = Some((job.key, rx));
        rayon::spawn(move || {
            let _ = tx.send(job.run(scale, &lut));
            repaint.request();
        });
    }

    /// Shows a pane-scale preview over the layer textures (the overlays).
    fn show_pane_pass(&mut self, ctx: &egui::Context, out: PreviewOut) {
        let opts = texture_options();
        let region = out.images.region;
        let layers = out.layers();
        // An overlay this pass did not compute would show an older edit.
        self.overlays
            .retain(|l, _| layers.iter().any(|(have, _)| have == l));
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
    }

    /// Writes a display-resolution preview into the layer textures.
    fn show_display_pass(&mut self, out: PreviewOut) {
        let region = out.images.region;
        let at = [region.x, region.y];
        let shadow = out.shadow;
        for (layer, img) in out.layers() {
            self.textures.write(TextureKey::Layer(layer), at, img);
        }
        self.shadow_rect = shadow;
        self.mark_dirty(region);
        self.clear_overlays();
        self.shown_full = true;
        self.stats.preview_scale = 1.0;
    }
}

/// The preview images that show `layers` (the refined pane shows the shading image).
fn preview_layers_of<'a>(layers: impl IntoIterator<Item = &'a Layer>) -> PreviewLayers {
    layers
        .into_iter()
        .fold(PreviewLayers::NONE, |w, l| PreviewLayers {
            composite: w.composite || *l == Layer::Composite,
            shading: w.shading || matches!(l, Layer::Shading | Layer::Refined),
            lambertian: w.lambertian || *l == Layer::Lambertian,
            shadow: w.shadow || *l == Layer::Shadow,
        })
}

/// The grid (cells on the long side) of the preview's shadow at `scale`.
fn shadow_grid(scale: f32) -> usize {
    ((PREVIEW_SHADOW_GRID as f32 * scale.max(0.5)) as usize).max(64)
}

/// The object's shadow for `light`, from the same library code as the export.
fn cast_preview_shadow(
    g: &crate::pipeline::ShadowGeometry,
    light: &LightEdit,
    settings: ShadowSettings,
    display: (usize, usize),
    grid: usize,
) -> Option<ShadowLayer> {
    shadow::cast(
        &g.caster,
        &g.ground,
        &light.light(),
        light.colors(),
        settings,
        display,
        grid,
    )
}

/// What a preview shadow was cast for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct ShadowKey {
    object_id: u64,
    light: LightEdit,
    settings: ShadowSettings,
    grid: usize,
}

/// The GPU preview's shadow casts (off the UI thread): the newest landed
/// and the one computing.
#[derive(Default)]
pub(super) struct ShadowCast {
    ready: Option<(ShadowKey, Option<Arc<ShadowLayer>>)>,
    in_flight: Option<(ShadowKey, std::sync::mpsc::Receiver<Option<ShadowLayer>>)>,
}

impl ShadowCast {
    pub(super) fn casting(&self) -> bool {
        self.in_flight.is_some()
    }

    /// Collects a finished cast; one for another object than `object_id`
    /// (placed since) is dropped, and so is a landed one of another object.
    fn poll(&mut self, object_id: Option<u64>) {
        if let Some((k, rx)) = &self.in_flight {
            match rx.try_recv() {
                Ok(s) => {
                    let k = *k;
                    self.in_flight = None;
                    if Some(k.object_id) == object_id {
                        self.ready = Some((k, s.map(Arc::new)));
                    }
                }
                Err(std::sync::mpsc::TryRecvError::Empty) => {}
                Err(std::sync::mpsc::TryRecvError::Disconnected) => self.in_flight = None,
            }
        }
        if self
            .ready
            .as_ref()
            .is_some_and(|(k, _)| Some(k.object_id) != object_id)
        {
            self.ready = None;
        }
    }
}

/// Everything one live-preview update reads, owned, so the
/// display-resolution pass can run off the UI thread.
pub(super) struct PreviewJob {
    key: ShownKey,
    analysis: Arc<crate::pipeline::ObjectAnalysis>,
    albedo: Option<Arc<AlbedoResult>>,
    refined: Option<Arc<Plane>>,
    shading_gain: f32,
    shadow: Option<Arc<crate::pipeline::ShadowGeometry>>,
    display: (usize, usize),
    base_composite: Arc<egui::ColorImage>,
    base_shading: Arc<egui::ColorImage>,
    /// The shadow's region in the layer textures now (drawn over or rewritten).
    old_shadow: Option<Rect>,
}

/// What a placement's analysis job needs to make its first CPU preview pass.
pub(super) struct FirstPreviewRequest {
    /// The light it will be shown under; `None`: the placement's estimate.
    pub(super) light: Option<LightEdit>,
    pub(super) shadow: ShadowSettings,
    pub(super) scale: f32,
    pub(super) lut: SrgbLut,
}

/// A placement's first CPU preview pass, made off the UI thread by its
/// analysis job and shown when the editor shows that placement under that
/// light (nothing harmonized or re-shaded yet: those land later).
pub struct FirstPreview {
    key: ShownKey,
    out: PreviewOut,
}

impl FirstPreview {
    /// The pass `request` asks for over `placed` (`None` without the scene's base images).
    pub(super) fn compute(
        placed: &Placed,
        scene: &SceneData,
        request: FirstPreviewRequest,
    ) -> Option<Self> {
        let light = request
            .light
            .unwrap_or_else(|| LightEdit::from_light(&placed.estimate));
        let key = ShownKey {
            object_id: placed.id,
            light,
            albedo_gen: 0,
            refined_gen: 0,
            shadow: request.shadow,
        };
        // Showing a placement restores the last one's region, shadow included.
        let job = PreviewJob::new(key, placed, scene, None, None, None)?;
        let out = job.run(request.scale, &request.lut);
        Some(Self { key: job.key, out })
    }
}

/// One live-preview update's images and the shadow region they hold.
pub(super) struct PreviewOut {
    /// The scale the images were computed at (1: display resolution).
    scale: f32,
    images: render::RegionImages,
    shadow: Option<Rect>,
    has_refined: bool,
}

impl PreviewOut {
    /// The layers the light changes that this pass computed, with their images.
    fn layers(self) -> Vec<(Layer, egui::ColorImage)> {
        let i = self.images;
        let mut v: Vec<_> = [
            (Layer::Composite, i.composite),
            (Layer::Lambertian, i.lambertian),
            (Layer::Shadow, i.shadow),
        ]
        .into_iter()
        .filter_map(|(l, img)| Some((l, img?)))
        .collect();
        if let Some(shading) = i.shading {
            if self.has_refined {
                v.push((Layer::Refined, shading.clone()));
            }
            v.push((Layer::Shading, shading));
        }
        v
    }
}

impl PreviewJob {
    /// The update `key` names for `placed` over `scene`'s base images
    /// (`None` without them), with the harmonized albedo and the refined
    /// shading when current, and the shadow region the textures hold.
    fn new(
        key: ShownKey,
        placed: &Placed,
        scene: &SceneData,
        albedo: Option<Arc<AlbedoResult>>,
        refined: Option<Arc<Plane>>,
        old_shadow: Option<Rect>,
    ) -> Option<Self> {
        Some(Self {
            key,
            analysis: Arc::clone(&placed.analysis),
            albedo,
            refined,
            shading_gain: placed.shading_gain,
            shadow: placed.shadow.as_ref().ok().map(Arc::clone),
            display: (scene.display.width(), scene.display.height()),
            base_composite: Arc::clone(scene.images.get(&Layer::Original)?),
            base_shading: Arc::clone(scene.images.get(&Layer::Shading)?),
            old_shadow,
        })
    }

    /// The shadow from the same library code as the export, on a grid that
    /// shrinks with the preview's scale.
    fn cast_shadow(&self, scale: f32) -> Option<ShadowLayer> {
        let g = self.shadow.as_deref()?;
        cast_preview_shadow(
            g,
            &self.key.light,
            self.key.shadow,
            self.display,
            shadow_grid(scale),
        )
    }

    /// The display region one update redraws: the crop, the shadow now and
    /// the shadow the layer textures hold.
    fn region(&self, shadow: Option<&ShadowLayer>) -> Rect {
        let mut region = self.analysis.rect;
        for r in shadow.map(|s| s.extent).into_iter().chain(self.old_shadow) {
            region = union(region, r);
        }
        region
    }

    /// The frame the GPU panes draw for this update, with `shadow`.
    fn gpu_frame(&self, shadow: Option<Arc<ShadowLayer>>, target: GpuTarget) -> GpuFrame {
        GpuFrame {
            region: self.region(shadow.as_deref()),
            analysis: Arc::clone(&self.analysis),
            harmonized: self.albedo.clone(),
            refined: self.refined.clone(),
            base_composite: Arc::clone(&self.base_composite),
            base_shading: Arc::clone(&self.base_shading),
            shadow,
            light: self.key.light,
            shading_gain: self.shading_gain,
            target,
        }
    }

    /// Every preview image at `scale` output pixels per display pixel (1:
    /// display resolution), over the crop, the shadow cast here for this
    /// light and the shadow shown.
    fn run(&self, scale: f32, lut: &SrgbLut) -> PreviewOut {
        let shadow = self.cast_shadow(scale);
        self.run_with(scale, lut, PreviewLayers::ALL, shadow.as_ref())
    }

    /// The `want`ed preview images at `scale` (every one at display
    /// resolution) with a given `shadow` cast.
    fn run_with(
        &self,
        scale: f32,
        lut: &SrgbLut,
        want: PreviewLayers,
        shadow: Option<&ShadowLayer>,
    ) -> PreviewOut {
        let light = self.key.light;
        let harmonized = self
            .albedo
            .as_ref()
            .map_or(&self.analysis.intrinsic.albedo, |a| &a.harmonized);
        let refined = self.refined.as_deref();
        let region = self.region(shadow);
        let base = render::RegionBase {
            composite: &self.base_composite,
            shading: &self.base_shading,
        };
        let images = if scale < 1.0 {
            let inputs = render::PreviewInputs {
                object: &self.analysis,
                light: &light,
                harmonized,
                refined,
                shading_gain: self.shading_gain,
            };
            render::preview_scaled(region, scale, &inputs, &base, shadow, lut, want)
        } else {
            let px = render::preview(
                &self.analysis,
                &light,
                harmonized,
                refined,
                self.shading_gain,
                lut,
            );
            render::preview_region(region, &px, &self.analysis.mask, &base, shadow, lut)
        };
        PreviewOut {
            scale,
            images,
            shadow: shadow.map(|s| s.extent),
            has_refined: refined.is_some(),
        }
    }
}
