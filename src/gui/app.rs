//! The editor application: state, the frame loop, menus and shortcuts.
//!
//! Built from an [`EditorConfig`] without a window, so tests drive it headless
//! through `egui_kittest` (`EditorApp::ui` is the whole frame). The UI thread
//! only polls results and runs the per-frame fast path (Lambertian shading +
//! recombination of the object's crop, a partial texture upload); decoding,
//! analysis, re-shading and export run in workers.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use eframe::egui::{
    self, Color32, ColorImage, Key, Pos2, Rect as ERect, Sense, TextureHandle, TextureOptions, Vec2,
};

use crate::buffer::{Plane, Rect};
use crate::compose::Placement;
use crate::light::LightOrigin;
use crate::output::union;
use crate::pipeline::{Options, Stages};
use crate::shadow::{self, ShadowSettings};

use super::autosave::{self, Autosave, AutosaveRecord, Recovery};
use super::commands::{self, Command};
use super::controls::{controls_ui, ControlAction, ControlsInfo};
use super::edit::{AlbedoControls, Edit, LightEdit};
use super::history::History;
use super::panes::{grid_rects, rgb_image, Layer, Placement2d, View};
use super::project::{absolute, Project, RecentEntry, RecentFiles, RecentKind, PROJECT_VERSION};
use super::render::{self, AlbedoResult, SrgbLut};
use super::session::{
    self, display_placement, ExportFormat, ExportRequest, ExportTarget, ObjectSource, Placed,
    SceneData, Source,
};
use super::worker::{is_cancelled, Job, ReshadeRequest, ReshadeWorker};

/// How the editor starts.
#[derive(Clone)]
pub struct EditorConfig {
    /// Background photo (`None`: the demo room).
    pub background: Option<PathBuf>,
    /// Object photo (`None`: the demo ball).
    pub object: Option<PathBuf>,
    /// The object's mask (`None`: its alpha, or `mask.*` beside it).
    pub mask: Option<PathBuf>,
    /// A project to open instead of the files above.
    pub project: Option<PathBuf>,
    pub stages: Stages,
    pub options: Options,
    /// Long side of the display resolution the editor analyses and previews at.
    pub display_max: usize,
    /// Size of the generated demo background.
    pub demo_size: (usize, usize),
    /// Inference backend shown in the status bar (set by the front end).
    pub backend_label: String,
    /// Where the recent-files list lives (`None`: not persisted).
    pub recent_path: Option<PathBuf>,
    /// Where the session autosaves (`None`: no autosave, no recovery;
    /// the binary uses [`Autosave::default_path`]).
    pub autosave_path: Option<PathBuf>,
    /// Start with the shadow tool on.
    pub shadow_tool: bool,
}

impl Default for EditorConfig {
    fn default() -> Self {
        Self {
            background: None,
            object: None,
            mask: None,
            project: None,
            stages: Stages::default(),
            options: Options::default(),
            display_max: 1600,
            demo_size: super::demo::DEMO_SIZE,
            backend_label: "built-in (CPU)".into(),
            recent_path: None,
            autosave_path: None,
            shadow_tool: false,
        }
    }
}

/// Timings the app keeps for the status bar and `--bench-drag`.
#[derive(Clone, Debug, Default)]
pub struct Stats {
    /// Duration of each live-preview update (fast path, incl. texture upload).
    pub preview_times: Vec<Duration>,
    /// When the newest refined result was shown, and its generation.
    pub refined_shown: Option<(u64, Instant)>,
    /// Time in the re-shader of the last result.
    pub last_reshade: Option<Duration>,
    /// Whole worker time of the last result.
    pub last_worker: Option<Duration>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum DragMode {
    Object,
    Pan,
    /// The shadow tool: the pointer is where the shadow's tip falls.
    Shadow,
}

/// The edit and the background, object and mask paths (autosave bookkeeping).
type AutosaveKey = (Edit, Option<PathBuf>, Option<PathBuf>, Option<PathBuf>);

/// What a re-shading request is for: object, light and its origin, albedo
/// controls, re-shading switch (a new request when it changes).
type ReshadeKey = (u64, LightEdit, LightOrigin, AlbedoControls, bool);

/// The newest refined shading from the worker and what it was computed for.
struct Refined {
    object_id: u64,
    light: LightEdit,
    origin: LightOrigin,
    reshading: bool,
    generation: u64,
    shading: Arc<Plane>,
}

/// What the live textures currently show (redraw when it changes).
#[derive(Clone, Copy, Debug, PartialEq)]
struct ShownKey {
    object_id: u64,
    light: LightEdit,
    albedo_gen: u64,
    refined_gen: u64,
    shadow: ShadowSettings,
}

struct ExportUi {
    open: bool,
    path: String,
    format: ExportFormat,
    layers_dir: String,
}

/// Long side of the grid the live preview computes the shadow on (display
/// pixels are then sampled bilinearly from it; the shadow is soft).
const PREVIEW_SHADOW_GRID: usize = 256;

/// How long placement input must rest before the object is re-analysed and an undo step recorded.
const SETTLE: Duration = Duration::from_millis(250);

/// The editor.
pub struct EditorApp {
    config: EditorConfig,
    ctx: Option<egui::Context>,
    started: bool,
    /// The current edit (what undo restores).
    pub edit: Edit,
    history: History<Edit>,
    scene: Option<Arc<SceneData>>,
    object: Option<Arc<ObjectSource>>,
    placed: Option<Placed>,
    scene_job: Option<Job<SceneData>>,
    object_job: Option<Job<ObjectSource>>,
    place_job: Option<(Placement, Job<Placed>)>,
    export_job: Option<Job<PathBuf>>,
    requested_placement: Option<Placement>,
    next_object_id: u64,
    reshade: ReshadeWorker,
    last_request: Option<ReshadeKey>,
    albedo: Option<(u64, u64, Arc<AlbedoResult>)>,
    albedo_gen: u64,
    refined: Option<Refined>,
    shown: Option<ShownKey>,
    textures: HashMap<Layer, TextureHandle>,
    bg_texture: Option<TextureHandle>,
    fg_texture: Option<TextureHandle>,
    view: View,
    maximised: Option<Layer>,
    errors: Vec<String>,
    notes: Vec<String>,
    autosave: Autosave,
    /// A session that did not end cleanly, offered until restored or discarded.
    recovery: Option<Box<AutosaveRecord>>,
    /// The session as first shown (not autosaved until it changes) and as last autosaved.
    autosave_base: Option<Project>,
    last_autosaved: Option<Project>,
    last_autosave_at: Option<Instant>,
    /// The edit and input paths last found saved (skips building the project each frame).
    autosave_key: Option<AutosaveKey>,
    autosave_failed: bool,
    recent: RecentFiles,
    export_ui: ExportUi,
    light_from_estimate: bool,
    /// The light as last taken from an estimate (None: from a project, the user's).
    estimated_light: Option<LightEdit>,
    /// How many of the next input loads keep the current placement (project: 2, mask: 1).
    keep_placement: u8,
    /// The next background load comes from a project (keep its light).
    from_project: bool,
    lut: SrgbLut,
    composite_at: Option<Placement2d>,
    sphere_rect: Option<ERect>,
    drag: Option<DragMode>,
    last_placement_input: Option<Instant>,
    last_exported: Option<PathBuf>,
    /// Timings (preview frames, refined results).
    pub stats: Stats,
    shortcuts_open: bool,
    /// Drags in the composite pane set the light from the shadow's tip.
    shadow_tool: bool,
    /// The display region the shadow covered on the last preview (redrawn when it moves).
    shadow_rect: Option<Rect>,
}

fn texture_options() -> TextureOptions {
    TextureOptions {
        magnification: egui::TextureFilter::Nearest,
        minification: egui::TextureFilter::Linear,
        ..TextureOptions::LINEAR
    }
}

fn is_project_file(p: &Path) -> bool {
    p.to_string_lossy().to_ascii_lowercase().ends_with(".json")
}

fn is_image_file(p: &Path) -> bool {
    matches!(
        p.extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref(),
        Some("png" | "jpg" | "jpeg" | "tif" | "tiff" | "webp" | "exr")
    )
}

impl EditorApp {
    /// An editor that will load `config`'s inputs on its first frame.
    #[must_use]
    pub fn new(config: EditorConfig) -> Self {
        let recent = RecentFiles::load(config.recent_path.clone());
        let autosave = Autosave::new(config.autosave_path.clone());
        let reshade = ReshadeWorker::new(config.stages.clone(), None);
        Self {
            ctx: None,
            started: false,
            edit: Edit::default(),
            history: History::new(Edit::default()),
            scene: None,
            object: None,
            placed: None,
            scene_job: None,
            object_job: None,
            place_job: None,
            export_job: None,
            requested_placement: None,
            next_object_id: 1,
            reshade,
            last_request: None,
            albedo: None,
            albedo_gen: 0,
            refined: None,
            shown: None,
            textures: HashMap::new(),
            bg_texture: None,
            fg_texture: None,
            view: View::default(),
            maximised: None,
            errors: Vec::new(),
            notes: Vec::new(),
            autosave,
            recovery: None,
            autosave_base: None,
            last_autosaved: None,
            last_autosave_at: None,
            autosave_key: None,
            autosave_failed: false,
            recent,
            export_ui: ExportUi {
                open: false,
                path: "composite.png".into(),
                format: ExportFormat::Png16,
                layers_dir: "layers".into(),
            },
            light_from_estimate: true,
            estimated_light: None,
            keep_placement: 0,
            from_project: false,
            lut: SrgbLut::default(),
            composite_at: None,
            sphere_rect: None,
            drag: None,
            last_placement_input: None,
            last_exported: None,
            stats: Stats::default(),
            shortcuts_open: false,
            shadow_tool: config.shadow_tool,
            shadow_rect: None,
            config,
        }
    }

    // ----- queries (tests, bench, screenshots) -----

    /// Whether any job runs, the placement waits for analysis, or re-shading is pending.
    #[must_use]
    pub fn is_busy(&self) -> bool {
        self.scene_job.is_some()
            || self.object_job.is_some()
            || self.place_job.is_some()
            || self.export_job.is_some()
            || self.placement_pending()
            || self.reshade_pending()
            || !self.started
    }

    /// Whether everything is loaded, analysed and shown (the screenshot moment).
    #[must_use]
    pub fn is_ready(&self) -> bool {
        !self.is_busy() && self.scene.is_some() && (self.object.is_none() || self.shown.is_some())
    }

    fn placement_pending(&self) -> bool {
        self.scene.is_some()
            && self.object.is_some()
            && self.placed.as_ref().map(|p| p.placement) != Some(self.edit.placement)
            && self.requested_placement != Some(self.edit.placement)
    }

    fn reshade_pending(&self) -> bool {
        let Some(p) = &self.placed else { return false };
        self.last_request != Some(self.reshade_key(p.id))
            || self.refined.as_ref().map(|r| r.generation) != Some(self.reshade.latest())
    }

    /// The error messages shown.
    #[must_use]
    pub fn errors(&self) -> &[String] {
        &self.errors
    }

    /// The estimated light, once the object is analysed.
    #[must_use]
    pub fn estimate(&self) -> Option<LightEdit> {
        self.placed
            .as_ref()
            .map(|p| LightEdit::from_light(&p.estimate))
    }

    /// The loaded background's file (`None`: demo or none).
    #[must_use]
    pub fn background_path(&self) -> Option<&Path> {
        self.scene.as_ref().and_then(|s| s.path.as_deref())
    }

    /// Whether a background is loaded.
    #[must_use]
    pub fn has_scene(&self) -> bool {
        self.scene.is_some()
    }

    /// Screen position of the object's centre in the composite pane (last frame).
    #[must_use]
    pub fn object_screen_center(&self) -> Option<Pos2> {
        let (at, scene) = (self.composite_at?, self.scene.as_ref()?);
        let c = self.edit.placement.center;
        Some(at.to_screen(Vec2::new(c[0], c[1]) * scene.scale))
    }

    /// The light sphere's rectangle (last frame).
    #[must_use]
    pub fn sphere_rect(&self) -> Option<ERect> {
        self.sphere_rect
    }

    /// Size of the object crop the live preview recomputes, `(w, h)`.
    #[must_use]
    pub fn preview_size(&self) -> Option<(usize, usize)> {
        self.placed
            .as_ref()
            .map(|p| (p.analysis.rect.width, p.analysis.rect.height))
    }

    /// Display size of the background.
    #[must_use]
    pub fn display_size(&self) -> Option<[usize; 2]> {
        self.scene.as_ref().map(|s| s.display_size())
    }

    /// The last export written.
    #[must_use]
    pub fn last_exported(&self) -> Option<&Path> {
        self.last_exported.as_deref()
    }

    /// Whether the shadow tool is on (drags in the composite pane move the shadow's tip).
    #[must_use]
    pub fn shadow_tool(&self) -> bool {
        self.shadow_tool
    }

    /// Turns the shadow tool on or off.
    pub fn set_shadow_tool(&mut self, on: bool) {
        self.shadow_tool = on;
    }

    /// Screen position of the object's foot (where the shadow tool's drag
    /// starts) in the composite pane, last frame; `None` without a ground.
    #[must_use]
    pub fn shadow_foot_screen(&self) -> Option<Pos2> {
        let at = self.composite_at?;
        let g = self.placed.as_ref()?.shadow.as_ref().ok()?;
        let f = g.caster.foot();
        Some(at.to_screen(Vec2::new(f.x, f.y)))
    }

    /// The display region the shadow darkened on the last preview (`None`: no shadow shown).
    #[must_use]
    pub fn shadow_region(&self) -> Option<Rect> {
        self.shadow_rect
    }

    /// The reshade generation last sent.
    #[must_use]
    pub fn latest_reshade_generation(&self) -> u64 {
        self.reshade.latest()
    }

    // ----- commands -----

    fn ctx_clone(&self) -> Option<egui::Context> {
        self.ctx.clone()
    }

    /// Opens a background (in a worker); errors are shown and keep the session.
    pub fn open_background(&mut self, source: Source) {
        let ctx = self.ctx_clone();
        let (stages, opts) = (self.config.stages.clone(), self.config.options);
        let (dmax, demo) = (self.config.display_max, self.config.demo_size);
        let name = match &source {
            Source::Demo => "Generating the demo room".to_owned(),
            Source::File { path, .. } => format!("Analysing background {}", file_name(path)),
        };
        if let Some(j) = self.scene_job.take() {
            j.cancel();
        }
        self.scene_job = Some(Job::spawn(name, session::SCENE_STAGES, ctx, move |jc| {
            session::load_scene(jc, &source, &stages, &opts, dmax, demo)
        }));
    }

    /// Opens an object (image + optional mask) in a worker.
    pub fn open_object(&mut self, source: Source) {
        let ctx = self.ctx_clone();
        let opts = self.config.options;
        let demo = self.config.demo_size;
        let name = match &source {
            Source::Demo => "Generating the demo object".to_owned(),
            Source::File { path, .. } => format!("Loading object {}", file_name(path)),
        };
        if let Some(j) = self.object_job.take() {
            j.cancel();
        }
        self.object_job = Some(Job::spawn(name, session::OBJECT_STAGES, ctx, move |jc| {
            session::load_object(jc, &source, &opts, demo)
        }));
    }

    /// Opens a mask for the current object's image.
    pub fn open_mask(&mut self, mask: PathBuf) {
        match self.object.as_ref().and_then(|o| o.path.clone()) {
            Some(path) => {
                self.keep_placement = 1;
                self.open_object(Source::File {
                    path,
                    mask: Some(mask),
                });
            }
            None => self
                .errors
                .push("open an object image first; the demo object has its own alpha".into()),
        }
    }

    /// Opens a project file; a malformed one is an error message.
    pub fn open_project(&mut self, path: &Path) {
        match Project::load(path) {
            Ok(p) => {
                self.apply_project(p);
                self.recent.push(RecentEntry {
                    kind: RecentKind::Project,
                    path: absolute(path),
                    mask: None,
                });
            }
            Err(e) => self.errors.push(format!("{e:#}")),
        }
    }

    /// Opens a project's inputs with its edit.
    fn apply_project(&mut self, p: Project) {
        self.edit = p.edit;
        self.history.reset(self.edit);
        self.keep_placement = 2;
        self.light_from_estimate = false;
        // The saved light stays the estimate if it was one (same result as before saving).
        self.estimated_light = (p.light_origin == LightOrigin::Estimated).then_some(p.edit.light);
        self.from_project = true;
        let bg = p
            .background
            .map_or(Source::Demo, |path| Source::File { path, mask: None });
        let obj = p.object.map_or(Source::Demo, |path| Source::File {
            path,
            mask: p.mask.clone(),
        });
        self.open_background(bg);
        self.open_object(obj);
    }

    // ----- autosave and recovery -----

    /// The session a previous editor left unfinished, while it is offered.
    #[must_use]
    pub fn recovery_offer(&self) -> Option<&AutosaveRecord> {
        self.recovery.as_deref()
    }

    /// Restores the offered session (its inputs, placement, light, controls).
    pub fn restore_autosave(&mut self) {
        if let Some(r) = self.recovery.take() {
            self.notes
                .push(format!("restored the session from {}", r.age_text()));
            self.apply_project(r.project);
            // Saved again (as this session) on the next change.
            self.autosave_base = None;
            self.autosave_key = None;
        }
    }

    /// Declines the offered session; its autosave is removed.
    pub fn discard_autosave(&mut self) {
        if self.recovery.take().is_some() {
            self.autosave.discard();
        }
    }

    /// The quit: saves the session as ended cleanly (nothing is offered next time).
    pub fn quit(&mut self) {
        if self.recovery.is_some() || self.autosave.path().is_none() {
            return;
        }
        // While inputs load, the last autosaved session is the one to close.
        let p = if self.scene.is_some() {
            Some(self.project())
        } else {
            self.last_autosaved.clone()
        };
        let r = match p {
            Some(p) => self.autosave.save(&p, true),
            None => {
                self.autosave.discard();
                Ok(())
            }
        };
        if let Err(e) = r {
            eprintln!("relight: {e:#}");
        }
    }

    /// Autosaves the session when it changed (not mid-gesture, at most every
    /// [`autosave::MIN_INTERVAL`], never over an autosave still offered).
    fn autosave_tick(&mut self, ctx: &egui::Context, gesture: bool) {
        if self.autosave.path().is_none()
            || self.recovery.is_some()
            || self.autosave_failed
            || gesture
            || self.scene.is_none()
            // Only at rest: the first base is the session as first shown
            // (estimate applied), not a state on the way there.
            || self.is_busy()
        {
            return;
        }
        // Cheap first: the edit and the inputs, before paths are canonicalised.
        let key = (
            self.edit,
            self.scene.as_ref().and_then(|s| s.path.clone()),
            self.object.as_ref().and_then(|o| o.path.clone()),
            self.object.as_ref().and_then(|o| o.mask_path.clone()),
        );
        if self.autosave_key.as_ref() == Some(&key) {
            return;
        }
        let p = self.project();
        let base = self.autosave_base.get_or_insert_with(|| p.clone());
        if *base == p || self.last_autosaved.as_ref() == Some(&p) {
            self.autosave_key = Some(key);
            return;
        }
        if let Some(t) = self.last_autosave_at {
            let e = t.elapsed();
            if e < autosave::MIN_INTERVAL {
                ctx.request_repaint_after(autosave::MIN_INTERVAL - e);
                return;
            }
        }
        match self.autosave.save(&p, false) {
            Ok(()) => {
                self.last_autosaved = Some(p);
                self.last_autosave_at = Some(Instant::now());
                self.autosave_key = Some(key);
            }
            Err(e) => {
                // Once: a read-only data folder must not flood the status bar.
                self.autosave_failed = true;
                self.notes.push(format!("{e:#}; autosave off"));
            }
        }
    }

    /// The project last autosaved by this editor (tests).
    #[must_use]
    pub fn last_autosaved(&self) -> Option<&Project> {
        self.last_autosaved.as_ref()
    }

    fn recovery_window(&mut self, ctx: &egui::Context) {
        let Some(r) = &self.recovery else { return };
        let what = match (&r.project.background, &r.project.object) {
            (Some(b), _) => file_name(b),
            (None, Some(o)) => file_name(o),
            (None, None) => "the demo scene".to_owned(),
        };
        let text = format!(
            "relight did not close normally. Restore the session on {what} from {}?",
            r.age_text()
        );
        let mut choice = None;
        egui::Window::new("Restore session")
            .collapsible(false)
            .resizable(false)
            .anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0])
            .show(ctx, |ui| {
                ui.label(text);
                ui.horizontal(|ui| {
                    if ui.button("Restore").clicked() {
                        choice = Some(true);
                    }
                    if ui.button("Discard").clicked() {
                        choice = Some(false);
                    }
                });
            });
        match choice {
            Some(true) => self.restore_autosave(),
            Some(false) => self.discard_autosave(),
            None => {}
        }
    }

    /// The project for the current session.
    #[must_use]
    pub fn project(&self) -> Project {
        Project {
            version: PROJECT_VERSION,
            background: self
                .scene
                .as_ref()
                .and_then(|s| s.path.as_deref())
                .map(absolute),
            object: self
                .object
                .as_ref()
                .and_then(|o| o.path.as_deref())
                .map(absolute),
            mask: self
                .object
                .as_ref()
                .and_then(|o| o.mask_path.as_deref())
                .map(absolute),
            edit: self.edit,
            light_origin: self.light_origin(),
        }
    }

    /// Saves the project (atomically); errors are shown.
    pub fn save_project(&mut self, path: &Path) {
        let p = self.project();
        let inputs: Vec<&Path> = [&p.background, &p.object, &p.mask]
            .into_iter()
            .flatten()
            .map(PathBuf::as_path)
            .collect();
        let r = crate::export::check_not_input(path, &inputs)
            .map_err(anyhow::Error::from)
            .and_then(|()| p.save(path));
        match r {
            Ok(()) => {
                self.notes.push(format!("saved project {}", path.display()));
                self.recent.push(RecentEntry {
                    kind: RecentKind::Project,
                    path: absolute(path),
                    mask: None,
                });
            }
            Err(e) => self.errors.push(format!("{e:#}")),
        }
    }

    /// Starts an export in a worker.
    pub fn export(&mut self, target: ExportTarget) {
        let (Some(scene), Some(object)) = (self.scene.clone(), self.object.clone()) else {
            self.errors
                .push("nothing to export: open a background and an object".into());
            return;
        };
        let albedo_edit = match &self.albedo {
            Some((_, _, a)) => a.edit,
            None => match &self.placed {
                Some(p) => render::albedo(&p.analysis, &self.edit.albedo).edit,
                None => self
                    .edit
                    .albedo
                    .resolve(&crate::harmonize::AlbedoEdit::default()),
            },
        };
        let req = ExportRequest {
            target,
            scene,
            object,
            edit: self.edit,
            light_origin: self.light_origin(),
            albedo_edit,
            stages: self.config.stages.clone(),
            opts: self.config.options,
        };
        let name = match &req.target {
            ExportTarget::Composite { path, .. } => format!("Exporting {}", file_name(path)),
            ExportTarget::Layers { dir } => format!("Exporting layers to {}", dir.display()),
        };
        if let Some(j) = self.export_job.take() {
            j.cancel();
        }
        self.export_job = Some(Job::spawn(
            name,
            session::EXPORT_STAGES,
            self.ctx_clone(),
            move |jc| session::export(jc, &req),
        ));
    }

    /// Undoes one step.
    pub fn undo(&mut self) {
        self.history.undo(&mut self.edit);
    }

    /// Redoes one step.
    pub fn redo(&mut self) {
        self.history.redo(&mut self.edit);
    }

    /// How many undo steps the history holds (bounded by [`super::history::MAX_STEPS`]).
    #[must_use]
    pub fn undo_len(&self) -> usize {
        self.history.undo_len()
    }

    fn reset_light(&mut self) {
        if let Some(e) = self.estimate() {
            // The estimate's colours too (white under the classical Retinex).
            self.edit.light = e;
            self.estimated_light = Some(self.edit.light);
        }
    }

    fn reshade_key(&self, object_id: u64) -> ReshadeKey {
        (
            object_id,
            self.edit.light,
            self.light_origin(),
            self.edit.albedo,
            self.edit.reshading,
        )
    }

    /// Whether the re-shading network is told the light is the estimate
    /// (its level may be corrected) or the user's (its level is kept): the
    /// user's once its direction, strength or ambient differ from the value
    /// last taken from an estimate (moving the object keeps it an estimate;
    /// undo or "Reset to estimate" make it one again; colours do not count, they
    /// tint the result outside the network). A project keeps the origin it was saved with.
    #[must_use]
    pub fn light_origin(&self) -> LightOrigin {
        let l = &self.edit.light;
        match &self.estimated_light {
            Some(e)
                if e.direction == l.direction
                    && e.strength == l.strength
                    && e.ambient == l.ambient =>
            {
                LightOrigin::Estimated
            }
            _ => LightOrigin::Set,
        }
    }

    fn reset_placement(&mut self) {
        if let (Some(s), Some(o)) = (&self.scene, &self.object) {
            self.edit.placement = Placement::default_for(
                s.full.width(),
                s.full.height(),
                o.linear.width,
                o.linear.height,
            );
        }
    }

    fn cancel_jobs(&mut self) {
        if let Some(j) = self.scene_job.take() {
            j.cancel();
        }
        if let Some(j) = self.object_job.take() {
            j.cancel();
        }
        if let Some((_, j)) = self.place_job.take() {
            j.cancel();
        }
        if let Some(j) = self.export_job.take() {
            j.cancel();
        }
        // Do not restart the analysis that was just cancelled.
        self.requested_placement = Some(self.edit.placement);
        self.notes.push("cancelled".into());
    }

    // ----- the frame -----

    fn start(&mut self, ctx: &egui::Context) {
        self.started = true;
        self.ctx = Some(ctx.clone());
        self.reshade = ReshadeWorker::new(self.config.stages.clone(), Some(ctx.clone()));
        match self.autosave.check() {
            Recovery::Nothing => {}
            Recovery::Offer(r) => self.recovery = Some(r),
            Recovery::SetAside { message } => self.notes.push(message),
        }
        if let Some(p) = self.config.project.clone() {
            self.open_project(&p);
            if self.scene_job.is_some() {
                return;
            }
        }
        let bg = self
            .config
            .background
            .clone()
            .map_or(Source::Demo, |path| Source::File { path, mask: None });
        let obj = self
            .config
            .object
            .clone()
            .map_or(Source::Demo, |path| Source::File {
                path,
                mask: self.config.mask.clone(),
            });
        self.open_background(bg);
        self.open_object(obj);
    }

    fn poll_jobs(&mut self, ctx: &egui::Context) {
        if let Some(r) = self.scene_job.as_ref().and_then(Job::poll) {
            self.scene_job = None;
            match r {
                Ok(scene) => {
                    self.notes.extend(scene.analysis.warnings.iter().cloned());
                    if let Some(p) = &scene.path {
                        self.recent.push(RecentEntry {
                            kind: RecentKind::Background,
                            path: absolute(p),
                            mask: None,
                        });
                    }
                    self.set_scene(ctx, scene);
                }
                Err(e) => self.job_error(e),
            }
        }
        if let Some(r) = self.object_job.as_ref().and_then(Job::poll) {
            self.object_job = None;
            match r {
                Ok(object) => {
                    if let Some(n) = &object.note {
                        self.notes.push(n.clone());
                    }
                    if let Some(p) = &object.path {
                        self.recent.push(RecentEntry {
                            kind: RecentKind::Object,
                            path: absolute(p),
                            mask: object.mask_path.as_deref().map(absolute),
                        });
                    }
                    self.fg_texture = Some(ctx.load_texture(
                        "relight-object",
                        object.overlay.clone(),
                        TextureOptions::LINEAR,
                    ));
                    self.object = Some(Arc::new(object));
                    self.new_inputs(false);
                }
                Err(e) => self.job_error(e),
            }
        }
        let place_done = self.place_job.as_ref().and_then(|(_, j)| j.poll());
        if let Some(r) = place_done {
            self.place_job = None;
            match r {
                Ok(placed) => self.set_placed(ctx, placed),
                Err(e) => {
                    if !is_cancelled(&e) {
                        self.errors.push(format!("{e:#}"));
                        // Keep the last good analysis; go back to its placement.
                        if let Some(p) = &self.placed {
                            self.edit.placement = p.placement;
                            self.history.rebase(self.edit);
                        }
                    }
                }
            }
        }
        if let Some(r) = self.export_job.as_ref().and_then(Job::poll) {
            self.export_job = None;
            match r {
                Ok(path) => {
                    self.notes.push(format!("exported {}", path.display()));
                    self.last_exported = Some(path);
                }
                Err(e) => self.job_error(e),
            }
        }
        if let Some(res) = self.reshade.poll() {
            self.stats.last_reshade = res.reshaded.then_some(res.reshade_time);
            self.stats.last_worker = Some(res.total_time);
            if let Some(e) = &res.error {
                self.errors.push(format!(
                    "re-shading failed, showing the Lambertian shading: {e}"
                ));
            }
            if self.albedo.as_ref().map(|a| (a.0, Arc::as_ptr(&a.2)))
                != Some((res.object_id, Arc::as_ptr(&res.albedo)))
            {
                self.albedo_gen += 1;
                self.albedo = Some((res.object_id, self.albedo_gen, res.albedo.clone()));
                self.upload_albedo();
            }
            self.refined = Some(Refined {
                object_id: res.object_id,
                light: res.light,
                origin: res.origin,
                reshading: res.reshading_requested,
                generation: res.generation,
                shading: res.refined.clone(),
            });
        }
    }

    fn job_error(&mut self, e: anyhow::Error) {
        if !is_cancelled(&e) {
            self.errors.push(format!("{e:#}"));
        }
    }

    /// New object or background: default placement (unless a project or a
    /// same-size background keeps it) and a fresh history.
    fn new_inputs(&mut self, keep: bool) {
        let kept = self.keep_placement > 0;
        self.keep_placement = self.keep_placement.saturating_sub(1);
        if !kept && !keep {
            self.reset_placement();
        }
        self.requested_placement = None;
        self.placed = None;
        self.shown = None;
        self.history.reset(self.edit);
    }

    fn set_scene(&mut self, ctx: &egui::Context, scene: SceneData) {
        let opts = texture_options();
        self.textures.clear();
        for (layer, img) in &scene.images {
            self.textures.insert(
                *layer,
                ctx.load_texture(layer.texture_name(), img.clone(), opts),
            );
        }
        if let Some(img) = scene.images.get(&Layer::Original) {
            self.bg_texture = Some(ctx.load_texture("relight-background", img.clone(), opts));
        }
        let same_size = self.scene.as_ref().is_some_and(|s| {
            (s.full.width(), s.full.height()) == (scene.full.width(), scene.full.height())
        });
        self.scene = Some(Arc::new(scene));
        self.new_inputs(same_size);
        // A project's background keeps the project's light; any other takes the estimate.
        self.light_from_estimate = !std::mem::take(&mut self.from_project);
    }

    fn set_placed(&mut self, ctx: &egui::Context, placed: Placed) {
        let opts = texture_options();
        for (layer, img) in &placed.images {
            match self.textures.get_mut(layer) {
                Some(t) => t.set(img.clone(), opts),
                None => {
                    self.textures.insert(
                        *layer,
                        ctx.load_texture(layer.texture_name(), img.clone(), opts),
                    );
                }
            }
        }
        if self.light_from_estimate {
            self.light_from_estimate = false;
            self.edit.light = LightEdit::from_light(&placed.estimate);
            self.estimated_light = Some(self.edit.light);
            self.history.rebase(self.edit);
        }
        self.placed = Some(Placed {
            images: HashMap::new(),
            ..placed
        });
        self.shown = None;
        // The textures were just replaced whole: no old shadow to clear.
        self.shadow_rect = None;
    }

    /// Starts the object analysis when the placement changed and settled.
    fn schedule_analysis(&mut self, gesture: bool) {
        let (Some(scene), Some(object)) = (self.scene.clone(), self.object.clone()) else {
            return;
        };
        if gesture || self.scene_job.is_some() || self.object_job.is_some() {
            return;
        }
        let p = self.edit.placement;
        if self.placed.as_ref().map(|x| x.placement) == Some(p)
            || self.requested_placement == Some(p)
        {
            return;
        }
        self.requested_placement = Some(p);
        let id = self.next_object_id;
        self.next_object_id += 1;
        let (stages, opts) = (self.config.stages.clone(), self.config.options);
        let opts = Options {
            max_size: self.config.display_max.max(opts.max_size),
            ..opts
        };
        if let Some((_, j)) = self.place_job.take() {
            j.cancel();
        }
        let job = Job::spawn(
            "Analysing the object",
            session::PLACE_STAGES,
            self.ctx_clone(),
            move |jc| session::analyse_placed(jc, id, &scene, &object, p, &stages, &opts),
        );
        self.place_job = Some((p, job));
    }

    /// Sends the re-shading worker the current edit when it changed.
    fn schedule_reshade(&mut self) {
        let Some(p) = &self.placed else { return };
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

    fn upload_albedo(&mut self) {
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
        let mut block = crop_image(base, rect);
        let full_rect = Rect { x: 0, y: 0, ..rect };
        session::blend_block(
            &mut block,
            full_rect,
            &rgb_image(&alb.harmonized, &self.lut),
            &p.analysis.mask,
        );
        if let Some(t) = self.textures.get_mut(&Layer::HarmonizedAlbedo) {
            t.set_partial([rect.x, rect.y], block, texture_options());
        }
    }

    /// The fast path: recomputes and uploads the object's crop when the light,
    /// the albedo or the refined shading changed.
    fn update_preview(&mut self) {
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
        if self.shown == Some(key) {
            return;
        }
        let t0 = Instant::now();
        let harmonized = albedo.map_or(&p.analysis.intrinsic.albedo, |a| &a.2.harmonized);
        let px = render::preview(
            &p.analysis,
            &self.edit.light,
            harmonized,
            refined.map(|r| r.shading.as_ref()),
            p.shading_gain,
            &self.lut,
        );
        // The shadow at display resolution, from the same library code as the export.
        let shadow = p.shadow.as_ref().ok().and_then(|g| {
            shadow::cast(
                &g.caster,
                &g.ground,
                &self.edit.light.light(),
                self.edit.light.colors(),
                self.edit.shadow,
                (scene.display.width(), scene.display.height()),
                PREVIEW_SHADOW_GRID,
            )
        });
        let mut region = px.rect;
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
        let imgs = render::preview_region(
            region,
            &px,
            &p.analysis.mask,
            &render::RegionBase {
                composite: base_c,
                shading: base_s,
            },
            shadow.as_ref(),
            &self.lut,
        );
        let at = [region.x, region.y];
        let opts = texture_options();
        let has_refined = refined.is_some();
        let mut upload = |layer: Layer, img: ColorImage| {
            if let Some(t) = self.textures.get_mut(&layer) {
                t.set_partial(at, img, opts);
            }
        };
        upload(Layer::Composite, imgs.composite);
        if has_refined {
            upload(Layer::Refined, imgs.shading.clone());
        }
        upload(Layer::Shading, imgs.shading);
        upload(Layer::Lambertian, imgs.lambertian);
        upload(Layer::Shadow, imgs.shadow);
        self.shadow_rect = shadow.map(|s| s.extent);
        self.shown = Some(key);
        self.stats.preview_times.push(t0.elapsed());
        if self.stats.preview_times.len() > 10_000 {
            self.stats.preview_times.drain(..5_000);
        }
        if has_refined {
            self.stats.refined_shown = Some((key.refined_gen, Instant::now()));
        }
    }

    /// Runs a registry command (from its shortcut or its menu entry).
    fn run_command(&mut self, ctx: &egui::Context, c: Command) {
        match c {
            Command::Redo => self.redo(),
            Command::Undo => self.undo(),
            Command::OpenObject => self.dialog_open_object(),
            Command::OpenBackground => self.dialog_open_background(),
            Command::SaveProject => self.dialog_save_project(),
            Command::Export => self.export_ui.open = true,
            Command::ResetLight => self.reset_light(),
            Command::Fit => self.view = View::default(),
            Command::OneToOne => {
                if let Some(at) = self.composite_at {
                    self.view.zoom = self.view.one_to_one(&at, ctx.pixels_per_point());
                }
            }
            Command::ZoomIn => {
                self.view.zoom = (self.view.zoom * 1.25).min(super::panes::ZOOM_RANGE.1);
            }
            Command::ZoomOut => {
                self.view.zoom = (self.view.zoom / 1.25).max(super::panes::ZOOM_RANGE.0);
            }
        }
    }

    fn handle_shortcuts(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        for info in commands::COMMANDS {
            if info
                .shortcuts
                .iter()
                .any(|s| ctx.input_mut(|i| i.consume_shortcut(s)))
            {
                self.run_command(ctx, info.command);
            }
        }
        let (pressed, shift, no_mods) = ctx.input(|i| {
            let p: Vec<Key> = Layer::ALL
                .iter()
                .map(|l| l.key())
                .chain([
                    commands::GRID,
                    Key::ArrowLeft,
                    Key::ArrowRight,
                    Key::ArrowUp,
                    Key::ArrowDown,
                ])
                .filter(|k| i.key_pressed(*k))
                .collect();
            (
                p,
                i.modifiers.shift,
                !i.modifiers.command && !i.modifiers.alt,
            )
        });
        if !no_mods {
            return;
        }
        for k in pressed {
            if let Some(l) = Layer::ALL.iter().find(|l| l.key() == k) {
                self.maximised = if self.maximised == Some(*l) {
                    None
                } else {
                    Some(*l)
                };
            } else if k == commands::GRID {
                self.maximised = None;
            } else if self.object.is_some() {
                let step =
                    if shift { 10.0 } else { 1.0 } / self.scene.as_ref().map_or(1.0, |s| s.scale);
                let c = &mut self.edit.placement.center;
                match k {
                    Key::ArrowLeft => c[0] -= step,
                    Key::ArrowRight => c[0] += step,
                    Key::ArrowUp => c[1] -= step,
                    Key::ArrowDown => c[1] += step,
                    _ => {}
                }
                self.last_placement_input = Some(Instant::now());
            }
        }
    }

    fn handle_dropped_files(&mut self, ctx: &egui::Context, central: ERect) {
        let (dropped, pos) = ctx.input(|i| {
            (
                i.raw
                    .dropped_files
                    .iter()
                    .map(|f| f.path().to_owned())
                    .collect::<Vec<_>>(),
                i.pointer.latest_pos(),
            )
        });
        if dropped.is_empty() {
            return;
        }
        let as_object = pos.is_some_and(|p| p.x > central.center().x);
        for path in dropped {
            if is_project_file(&path) {
                self.open_project(&path);
            } else if !is_image_file(&path) {
                self.errors.push(format!(
                    "not an image or project file (png, jpg, tif, webp, exr, .relight.json): {}",
                    path.display()
                ));
            } else if as_object {
                self.open_object(Source::File { path, mask: None });
            } else {
                self.open_background(Source::File { path, mask: None });
            }
        }
    }

    fn drop_overlay(&self, ui: &egui::Ui, central: ERect) {
        let hovering = ui.input(|i| !i.raw.hovered_files.is_empty());
        if !hovering {
            return;
        }
        let painter = ui.ctx().layer_painter(egui::LayerId::new(
            egui::Order::Foreground,
            egui::Id::unique("relight-drop"),
        ));
        let pos = ui.input(|i| i.pointer.latest_pos());
        let (left, right) = central.split_left_right_at_x(central.center().x);
        for (r, text, active) in [
            (
                left,
                "Drop: background",
                pos.is_some_and(|p| p.x <= central.center().x),
            ),
            (
                right,
                "Drop: object",
                pos.is_some_and(|p| p.x > central.center().x),
            ),
        ] {
            let fill = if active {
                Color32::from_rgba_unmultiplied(40, 120, 255, 110)
            } else {
                Color32::from_rgba_unmultiplied(0, 0, 0, 150)
            };
            painter.rect_filled(r.shrink(6.0), 8.0, fill);
            painter.text(
                r.center(),
                egui::Align2::CENTER_CENTER,
                text,
                egui::FontId::proportional(28.0),
                Color32::WHITE,
            );
        }
        painter.text(
            central.center_bottom() - Vec2::new(0.0, 24.0),
            egui::Align2::CENTER_CENTER,
            "project files (.relight.json) open the project",
            egui::FontId::proportional(16.0),
            Color32::WHITE,
        );
    }

    // ----- dialogs (rfd returns None without a portal; nothing happens then) -----

    fn dialog_open_background(&mut self) {
        if let Some(path) = image_dialog().set_title("Open background").pick_file() {
            self.open_background(Source::File { path, mask: None });
        }
    }

    fn dialog_open_object(&mut self) {
        if let Some(path) = image_dialog().set_title("Open object").pick_file() {
            self.open_object(Source::File { path, mask: None });
        }
    }

    fn dialog_open_mask(&mut self) {
        if let Some(path) = image_dialog().set_title("Open mask").pick_file() {
            self.open_mask(path);
        }
    }

    fn dialog_open_project(&mut self) {
        if let Some(path) = rfd::FileDialog::new()
            .set_title("Open project")
            .add_filter("relight project", &["json"])
            .pick_file()
        {
            self.open_project(&path);
        }
    }

    fn dialog_save_project(&mut self) {
        if let Some(path) = rfd::FileDialog::new()
            .set_title("Save project")
            .set_file_name("project.relight.json")
            .add_filter("relight project", &["json"])
            .save_file()
        {
            self.save_project(&path);
        }
    }

    fn menu_ui(&mut self, ui: &mut egui::Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if ui.button("New (demo scene)").clicked() {
                    self.keep_placement = 0;
                    self.light_from_estimate = true;
                    self.open_background(Source::Demo);
                    self.open_object(Source::Demo);
                    ui.close();
                }
                for c in [Command::OpenBackground, Command::OpenObject] {
                    if c.button(ui, true) {
                        ui.close();
                        self.run_command(ui.ctx(), c);
                    }
                }
                if ui.button("Open mask…").clicked() {
                    ui.close();
                    self.dialog_open_mask();
                }
                if ui.button("Open project…").clicked() {
                    ui.close();
                    self.dialog_open_project();
                }
                ui.menu_button("Open recent", |ui| {
                    if self.recent.entries.is_empty() {
                        ui.label("(none)");
                    }
                    for e in self.recent.entries.clone() {
                        let kind = match e.kind {
                            RecentKind::Background => "background",
                            RecentKind::Object => "object",
                            RecentKind::Project => "project",
                        };
                        if ui.button(format!("{kind}: {}", e.path.display())).clicked() {
                            ui.close();
                            match e.kind {
                                RecentKind::Background => self.open_background(Source::File {
                                    path: e.path,
                                    mask: None,
                                }),
                                RecentKind::Object => self.open_object(Source::File {
                                    path: e.path,
                                    mask: e.mask,
                                }),
                                RecentKind::Project => self.open_project(&e.path),
                            }
                        }
                    }
                });
                ui.separator();
                for c in [Command::SaveProject, Command::Export] {
                    if c.button(ui, true) {
                        ui.close();
                        self.run_command(ui.ctx(), c);
                    }
                }
                ui.separator();
                if ui.button("Quit").clicked() {
                    ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
                }
            });
            ui.menu_button("Edit", |ui| {
                let can = [
                    (Command::Undo, self.history.can_undo(&self.edit)),
                    (Command::Redo, self.history.can_redo()),
                ];
                for (c, enabled) in can {
                    if c.button(ui, enabled) {
                        self.run_command(ui.ctx(), c);
                        ui.close();
                    }
                }
                ui.separator();
                if Command::ResetLight.button(ui, true) {
                    self.run_command(ui.ctx(), Command::ResetLight);
                    ui.close();
                }
                if ui
                    .add(egui::Button::new("Nudge object").shortcut_text("Arrows (Shift: 10 px)"))
                    .clicked()
                {
                    ui.close();
                }
            });
            ui.menu_button("View", |ui| {
                for l in Layer::ALL {
                    let key = format!("{:?}", l.key()).replace("Num", "");
                    if ui
                        .add(
                            egui::Button::selectable(self.maximised == Some(l), l.name())
                                .shortcut_text(key),
                        )
                        .clicked()
                    {
                        self.maximised = Some(l);
                        ui.close();
                    }
                }
                if ui
                    .add(
                        egui::Button::selectable(self.maximised.is_none(), "2x2 grid")
                            .shortcut_text("Esc"),
                    )
                    .clicked()
                {
                    self.maximised = None;
                    ui.close();
                }
                ui.separator();
                for c in [Command::Fit, Command::OneToOne] {
                    if c.button(ui, true) {
                        self.run_command(ui.ctx(), c);
                        ui.close();
                    }
                }
                ui.add(egui::Button::new("Zoom").shortcut_text("Wheel / pinch, Ctrl+= Ctrl+-"));
                ui.add(egui::Button::new("Pan").shortcut_text("Space-drag / middle-drag"));
                ui.add(egui::Button::new("Compare with original").shortcut_text("hold B"));
                ui.add(egui::Button::new("Maximise pane").shortcut_text("double-click"));
            });
            ui.menu_button("Help", |ui| {
                if ui.button("Shortcuts").clicked() {
                    self.shortcuts_open = true;
                    ui.close();
                }
            });
        });
    }

    fn status_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.label(format!("backend: {}", self.config.backend_label));
            ui.separator();
            let intrinsic = self.config.stages.intrinsic.name();
            ui.label(
                if intrinsic.contains(crate::infer::builtin::INTRINSIC_NAME) {
                    "layers: learned (RGB shading)".to_owned()
                } else {
                    format!("layers: {intrinsic}")
                },
            );
            ui.separator();
            let normals = self.config.stages.normals.name();
            ui.label(if normals.contains(crate::infer::builtin::NORMALS_NAME) {
                "normals: learned (object), layout prior (scene)".to_owned()
            } else {
                format!("normals: {normals}")
            });
            ui.separator();
            let resh = self.config.stages.reshader.name().to_owned();
            let t = match (self.edit.reshading, self.stats.last_reshade) {
                (false, _) => "re-shading off".to_owned(),
                (true, Some(d)) => {
                    format!("re-shader: {resh} · last {:.1} ms", d.as_secs_f64() * 1e3)
                }
                (true, None) => format!("re-shader: {resh}"),
            };
            ui.label(t);
            ui.separator();
            let mut cancel = false;
            let jobs: Vec<(String, f32, String)> = [
                self.scene_job
                    .as_ref()
                    .map(|j| (j.name.clone(), j.fraction(), j.progress(), j.stages.len())),
                self.object_job
                    .as_ref()
                    .map(|j| (j.name.clone(), j.fraction(), j.progress(), j.stages.len())),
                self.place_job
                    .as_ref()
                    .map(|(_, j)| (j.name.clone(), j.fraction(), j.progress(), j.stages.len())),
                self.export_job
                    .as_ref()
                    .map(|j| (j.name.clone(), j.fraction(), j.progress(), j.stages.len())),
            ]
            .into_iter()
            .flatten()
            .map(|(name, f, (i, stage), n)| (name, f, format!("{stage} ({}/{n})", i + 1)))
            .collect();
            for (name, f, stage) in &jobs {
                ui.label(name);
                ui.add(
                    egui::ProgressBar::new(*f)
                        .desired_width(120.0)
                        .text(stage.as_str()),
                );
            }
            if !jobs.is_empty() && ui.button("Cancel").clicked() {
                cancel = true;
            }
            if cancel {
                self.cancel_jobs();
            }
            if jobs.is_empty() {
                if self.placement_pending() {
                    ui.label("placing…");
                } else if let Some(n) = self.notes.last() {
                    ui.label(n);
                }
            }
            ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                ui.label(format!("zoom {:.0}%", self.view.zoom * 100.0));
                if let Some(s) = &self.scene {
                    ui.label(format!("{}x{}", s.full.width(), s.full.height()));
                }
            });
        });
    }

    fn errors_ui(&mut self, ctx: &egui::Context) {
        if self.errors.is_empty() {
            return;
        }
        let mut dismiss = false;
        egui::Window::new("Problem")
            .collapsible(false)
            .resizable(false)
            .anchor(egui::Align2::CENTER_TOP, Vec2::new(0.0, 60.0))
            .show(ctx, |ui| {
                for e in self.errors.iter().rev().take(5) {
                    ui.colored_label(Color32::from_rgb(255, 120, 100), e);
                }
                ui.label("The session is unchanged.");
                if ui.button("Dismiss").clicked() {
                    dismiss = true;
                }
            });
        if dismiss {
            self.errors.clear();
        }
    }

    fn export_window(&mut self, ctx: &egui::Context) {
        if !self.export_ui.open {
            return;
        }
        let mut open = true;
        let mut action = None;
        egui::Window::new("Export")
            .open(&mut open)
            .collapsible(false)
            .show(ctx, |ui| {
                ui.label("Full resolution; files are written atomically and never over an input.");
                ui.horizontal(|ui| {
                    for f in [ExportFormat::Png8, ExportFormat::Png16, ExportFormat::Exr] {
                        if ui.radio(self.export_ui.format == f, f.label()).clicked() {
                            self.export_ui.format = f;
                            let p =
                                PathBuf::from(&self.export_ui.path).with_extension(f.extension());
                            self.export_ui.path = p.display().to_string();
                        }
                    }
                });
                ui.horizontal(|ui| {
                    let l = ui.label("Composite file");
                    ui.text_edit_singleline(&mut self.export_ui.path)
                        .labelled_by(l.id);
                    if ui.button("Browse…").clicked() {
                        if let Some(p) = rfd::FileDialog::new()
                            .set_file_name(format!(
                                "composite.{}",
                                self.export_ui.format.extension()
                            ))
                            .save_file()
                        {
                            self.export_ui.path = p.display().to_string();
                        }
                    }
                });
                if ui.button("Export composite").clicked() {
                    let mut path = PathBuf::from(self.export_ui.path.trim());
                    if path.extension().and_then(|e| e.to_str())
                        != Some(self.export_ui.format.extension())
                    {
                        path = path.with_extension(self.export_ui.format.extension());
                    }
                    action = Some(ExportTarget::Composite {
                        path,
                        format: self.export_ui.format,
                    });
                }
                ui.separator();
                ui.horizontal(|ui| {
                    let l = ui.label("Layers folder");
                    ui.text_edit_singleline(&mut self.export_ui.layers_dir)
                        .labelled_by(l.id);
                    if ui.button("Choose…").clicked() {
                        if let Some(p) = rfd::FileDialog::new().pick_folder() {
                            self.export_ui.layers_dir = p.display().to_string();
                        }
                    }
                });
                if ui.button("Export all layers").clicked() {
                    action = Some(ExportTarget::Layers {
                        dir: PathBuf::from(self.export_ui.layers_dir.trim()),
                    });
                }
                if let Some(p) = &self.last_exported {
                    ui.small(format!("last: {}", p.display()));
                }
            });
        self.export_ui.open = open;
        if let Some(t) = action {
            self.export(t);
        }
    }

    fn shortcuts_window(&mut self, ctx: &egui::Context) {
        let mut open = self.shortcuts_open;
        egui::Window::new("Shortcuts")
            .open(&mut open)
            .show(ctx, |ui| {
                egui::Grid::new("shortcuts").show(ui, |ui| {
                    let rows: &[(&str, &str)] = &[
                        ("1..9, 0", "maximise a layer (again: back to the grid)"),
                        ("Esc", "2x2 grid"),
                        ("double-click a pane", "maximise / restore it"),
                        (
                            "wheel, pinch",
                            "zoom (over the object in the composite: scale it)",
                        ),
                        ("space-drag, middle-drag", "pan"),
                        ("drag in the composite", "move the object"),
                        ("arrows (Shift)", "nudge the object 1 (10) px"),
                        ("drag on the sphere", "light direction"),
                        ("hold B", "compare with the original"),
                    ];
                    for (k, what) in rows {
                        ui.monospace(*k);
                        ui.label(*what);
                        ui.end_row();
                    }
                    for info in commands::COMMANDS {
                        ui.monospace(info.command.shortcut_text(ui.ctx()));
                        ui.label(info.help);
                        ui.end_row();
                    }
                });
            });
        self.shortcuts_open = open;
    }

    fn panes_ui(&mut self, ui: &mut egui::Ui) {
        let area = ui.available_rect_before_wrap();
        ui.allocate_rect(area, Sense::hover());
        let Some(scene) = self.scene.clone() else {
            ui.put(area, egui::Spinner::new().size(48.0));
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
        for (layer, rect) in layers {
            self.pane_ui(ui, layer, rect.shrink(2.0), size, &scene);
        }
    }

    fn pane_ui(
        &mut self,
        ui: &mut egui::Ui,
        layer: Layer,
        rect: ERect,
        size: Vec2,
        scene: &Arc<SceneData>,
    ) {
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
        painter.rect_filled(rect, 0.0, Color32::from_gray(24));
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
            if let Some(t) = &self.bg_texture {
                painter.image(t.id(), at.image_rect(), uv, Color32::WHITE);
            }
            if let (Some(t), Some(r)) = (&self.fg_texture, footprint) {
                painter.image(t.id(), r, uv, Color32::WHITE);
            }
        } else if let Some(t) = self.textures.get(&shown_layer) {
            painter.image(t.id(), at.image_rect(), uv, Color32::WHITE);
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
        if layer == Layer::Composite && (self.place_job.is_some() || object_moved) {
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
    }

    /// Sets the light's direction so the shadow of the object's top falls at
    /// `tip` (display pixels): azimuth from the direction foot -> tip,
    /// elevation from its length against the object's height.
    fn drag_shadow_tip(&mut self, tip: Vec2) {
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
    fn shadow_tool_overlay(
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

    /// One frame of the whole editor into `ui` (eframe's `App::ui` and the test harness call this).
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        if !self.started {
            self.start(&ctx);
        }
        self.poll_jobs(&ctx);
        self.handle_shortcuts(&ctx);

        egui::Panel::top("relight-menu").show(ui, |ui| self.menu_ui(ui));
        egui::Panel::bottom("relight-status").show(ui, |ui| self.status_ui(ui));
        let info = ControlsInfo {
            estimate: self.estimate(),
            shading_gain: self.placed.as_ref().map_or(1.0, |p| p.shading_gain),
            albedo_estimate: self.albedo.as_ref().map(|a| a.2.estimate),
            has_object: self.object.is_some(),
            reshader: self.config.stages.reshader.name().to_owned(),
            light_origin: self.light_origin(),
            shadow_tool: self.shadow_tool,
            shadow_note: self.placed.as_ref().map(|p| match &p.shadow {
                Ok(g) => match g.ground.source {
                    shadow::GroundSource::Scene => "on the floor under the object".to_owned(),
                    shadow::GroundSource::Assumed => {
                        "no floor in the scene's normals: an assumed floor".to_owned()
                    }
                },
                Err(e) => format!("{e}: no shadow"),
            }),
        };
        let mut edit = self.edit;
        let (actions, sphere) = egui::Panel::right("relight-controls")
            .resizable(false)
            .exact_size(290.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical()
                    .show(ui, |ui| controls_ui(ui, &mut edit, &info))
                    .inner
            })
            .inner;
        if edit.placement != self.edit.placement {
            self.last_placement_input = Some(Instant::now());
        }
        self.edit = edit;
        self.sphere_rect = Some(sphere);
        for a in actions {
            match a {
                ControlAction::ResetLight => self.reset_light(),
                ControlAction::ResetPlacement => self.reset_placement(),
                ControlAction::ToggleShadowTool => self.shadow_tool = !self.shadow_tool,
                ControlAction::ResetAlbedo => {
                    self.edit.albedo = AlbedoControls {
                        auto: self.edit.albedo.auto,
                        auto_strength: self.edit.albedo.auto_strength,
                        ..AlbedoControls::default()
                    }
                }
            }
        }
        self.schedule_reshade();
        self.update_preview();
        let central = egui::CentralPanel::default()
            .frame(egui::Frame::new().fill(Color32::from_gray(16)))
            .show(ui, |ui| {
                self.panes_ui(ui);
                ui.max_rect()
            })
            .inner;
        self.handle_dropped_files(&ctx, central);
        self.drop_overlay(ui, central);
        self.errors_ui(&ctx);
        self.recovery_window(&ctx);
        self.export_window(&ctx);
        self.shortcuts_window(&ctx);

        // One undo step per gesture; analysis once the placement rests.
        let resting = self
            .last_placement_input
            .is_none_or(|t| t.elapsed() >= SETTLE);
        let gesture = ctx.input(|i| {
            i.pointer.any_down()
                || [
                    Key::ArrowLeft,
                    Key::ArrowRight,
                    Key::ArrowUp,
                    Key::ArrowDown,
                ]
                .iter()
                .any(|k| i.key_down(*k))
        }) || !resting;
        self.history.observe(&self.edit, gesture);
        self.schedule_analysis(gesture);
        self.autosave_tick(&ctx, gesture);
        if self.is_busy() {
            ctx.request_repaint_after(Duration::from_millis(if resting { 100 } else { 30 }));
        }
    }
}

fn image_dialog() -> rfd::FileDialog {
    rfd::FileDialog::new().add_filter(
        "images",
        &["png", "jpg", "jpeg", "tif", "tiff", "webp", "exr"],
    )
}

fn file_name(p: &Path) -> String {
    p.file_name().map_or_else(
        || p.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

fn crop_image(img: &ColorImage, rect: Rect) -> ColorImage {
    let w = img.width();
    let mut px = Vec::with_capacity(rect.width * rect.height);
    for y in rect.y..rect.y + rect.height {
        let row = y * w;
        px.extend_from_slice(&img.pixels[row + rect.x..row + rect.x + rect.width]);
    }
    ColorImage::new([rect.width, rect.height], px)
}

impl eframe::App for EditorApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        EditorApp::ui(self, ui);
    }
}
