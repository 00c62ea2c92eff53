//! The editor application: its state, the commands it exposes and the frame loop.
//!
//! Built from an [`EditorConfig`] without a window, so tests drive it headless
//! through `egui_kittest` (`EditorApp::ui` is the whole frame). The UI thread
//! only polls results and runs the per-frame fast path (Lambertian shading +
//! recombination of the object's crop, a partial texture upload); decoding,
//! analysis, re-shading and export run in workers ([`super::jobs`]).
//!
//! The rest of the app's methods live beside this file, by what they draw or
//! handle: `panes_ui` (the layer panes and their drags), `preview` (the live
//! preview and re-shading requests), `status` (menus, status bar, windows),
//! `input` (commands, shortcuts, dropped files, dialogs) and `recovery`
//! (autosave and the restore offer).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use eframe::egui::{
    self, Color32, Key, Pos2, Rect as ERect, Sense, TextureHandle, TextureOptions, Vec2,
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
use super::gpu_preview::{self, GpuFrame, GpuLayer, GpuTarget};
use super::history::History;
use super::jobs::{JobKind, JobOutput, Jobs, LoadIntent};
use super::panes::{grid_rects, rgb_image, Layer, Placement2d, View};
use super::project::{absolute, Project, RecentEntry, RecentFiles, RecentKind, PROJECT_VERSION};
use super::render::{self, PreviewLayers, SrgbLut};
use super::session::{
    self, display_placement, ExportRequest, ExportTarget, ObjectSource, Placed, SceneData, Source,
};
use super::worker::{is_cancelled, Job, Repaint, ReshadeRequest, ReshadeWorker};
use crate::export::ExportFormat;
use crate::pipeline::AlbedoResult;

mod input;
mod layer_textures;
mod panes_ui;
mod preview;
mod recovery;
mod status;

use layer_textures::{LayerTextures, TextureKey};
pub use preview::FirstPreview;
use preview::FirstPreviewRequest;

/// What an object analysis is made for: the placement and the fine-shading
/// share (`Edit::fine_shading`); a change of either analyses it again.
type AnalysisKey = (Placement, Option<f32>);

/// The key a finished analysis was made for.
fn analysed_key(p: &Placed) -> AnalysisKey {
    (p.placement, p.fine_shading)
}

/// The live preview's thread pool: one thread per core, named.
fn preview_pool() -> Option<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(std::thread::available_parallelism().map_or(2, usize::from))
        .thread_name(|i| format!("relight: preview {i}"))
        .build()
        .ok()
}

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
    /// Long side the object's crop is first analysed at after each
    /// placement (resized to the display crop, then refined at the display
    /// resolution once the object rests): what makes a placement editable
    /// quickly (`--bench-open`'s first edit and re-analysis).
    pub working_size: usize,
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
    /// Keep the live preview on the CPU even when the window draws with
    /// wgpu (`--cpu-preview`; the GPU preview is the default there).
    pub cpu_preview: bool,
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
            working_size: WORKING_SIZE,
            demo_size: super::demo::DEMO_SIZE,
            backend_label: "built-in (CPU)".into(),
            recent_path: None,
            autosave_path: None,
            shadow_tool: false,
            cpu_preview: false,
        }
    }
}

/// Timings the app keeps for the status bar and `--bench-drag`.
#[derive(Clone, Debug, Default)]
pub struct Stats {
    /// Duration of each live-preview update (fast path, incl. texture upload).
    pub preview_times: Vec<Duration>,
    /// Output pixels per display pixel of the last live-preview update (1:
    /// display resolution; less while dragging, at the panes' scale).
    pub preview_scale: f32,
    /// Whether the last live-preview update went to the GPU panes (then
    /// its time is the shadow's cast and the hand-over, not pixels).
    pub preview_gpu: bool,
    /// When the newest refined result was shown, and its generation.
    pub refined_shown: Option<(u64, Instant)>,
    /// Time in the re-shader of the last result.
    pub last_reshade: Option<Duration>,
    /// Whole worker time of the last result.
    pub last_worker: Option<Duration>,
    /// Where the last UI pass spent its time (`--bench-open` reports the
    /// longest pass's parts).
    pub frame_parts: Vec<(&'static str, Duration)>,
}

impl Stats {
    fn part(&mut self, what: &'static str, since: Instant) {
        self.frame_parts.push((what, since.elapsed()));
    }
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

/// Default [`EditorConfig::working_size`]: the built-in intrinsic network's
/// own size ([`crate::infer::builtin::INTRINSIC_SIZE`]; the normals and
/// depth networks see 256 px), so a larger working crop adds no detail the
/// networks see, only pixels to split and resize (the albedo's detail comes
/// back from the display crop in [`crate::pipeline::ObjectAnalysis::upsampled`]).
pub const WORKING_SIZE: usize = crate::infer::builtin::INTRINSIC_SIZE;

/// How long placement input must rest before the object is re-analysed and an undo step recorded.
const SETTLE: Duration = Duration::from_millis(250);

/// The editor.
pub struct EditorApp {
    config: EditorConfig,
    /// The window's repaint requests, shared with every job (attached on the first frame).
    repaint: Repaint,
    started: bool,
    /// The current edit (what undo restores).
    pub edit: Edit,
    history: History<Edit>,
    scene: Option<Arc<SceneData>>,
    object: Option<Arc<ObjectSource>>,
    placed: Option<Placed>,
    /// A display-resolution analysis of `placed`'s placement, shown once the
    /// re-shading worker has answered for it (so its albedo and refined
    /// shading land in the same frame, without a flash of the raw layers).
    refining: Option<Placed>,
    /// The `placed` analysis whose refinement was started.
    refine_requested: Option<u64>,
    jobs: Jobs,
    /// The placement and fine-shading share last sent to be analysed.
    requested_placement: Option<AnalysisKey>,
    next_object_id: u64,
    reshade: ReshadeWorker,
    last_request: Option<ReshadeKey>,
    albedo: Option<(u64, u64, Arc<AlbedoResult>)>,
    albedo_gen: u64,
    refined: Option<Refined>,
    shown: Option<ShownKey>,
    /// The scene's layers and clean background, made when first drawn.
    textures: LayerTextures,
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
    lut: SrgbLut,
    /// Threads of the live preview's per-frame pass (`None`: the global
    /// pool). Its own, so a drag frame does not queue behind the global
    /// pool's background work (the re-shader's resizes, a refinement).
    preview_pool: Option<rayon::ThreadPool>,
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
    /// The display region the shadow covered in the layer textures (redrawn when it moves).
    shadow_rect: Option<Rect>,
    /// Whether the layer textures show `shown` at display resolution (else a
    /// drag frame showed it at pane scale, in `overlays`).
    shown_full: bool,
    /// Physical pixels per display pixel of the largest pane drawn last frame.
    pane_scale: f32,
    /// Pane-scale images of the live preview drawn over the layer textures
    /// while the light is dragged, and the display region they cover.
    overlays: HashMap<Layer, TextureHandle>,
    overlay_region: Option<Rect>,
    /// Where the live preview runs in a shader (the wgpu renderer), and
    /// the frame the panes draw over `overlay_region` instead of `overlays`.
    gpu_target: Option<GpuTarget>,
    gpu_frame: Option<Arc<GpuFrame>>,
    /// The drag frames' shadow (GPU and CPU preview alike), cast on the
    /// thread pool, and whether the frame shown has an older light's cast
    /// (drawn again when it lands).
    shadow_cast: preview::ShadowCast,
    shadow_stale: bool,
    /// The display-resolution preview computing off the UI thread, for this edit.
    display_pass: Option<(ShownKey, std::sync::mpsc::Receiver<preview::PreviewOut>)>,
    /// The last placement's first CPU preview pass, made by its analysis job.
    first_preview: Option<Box<FirstPreview>>,
    /// The display region where the layer textures differ from the scene's
    /// images (the object's crops and shadows since the scene was set).
    dirty: Option<Rect>,
}

/// The window's clear colour, seen between the panes.
pub const CLEAR: Color32 = Color32::from_gray(16);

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
        let repaint = Repaint::default();
        let reshade = ReshadeWorker::new(config.stages.clone(), repaint.clone());
        Self {
            repaint,
            started: false,
            edit: Edit::default(),
            history: History::new(Edit::default()),
            scene: None,
            object: None,
            placed: None,
            refining: None,
            refine_requested: None,
            jobs: Jobs::default(),
            requested_placement: None,
            next_object_id: 1,
            reshade,
            last_request: None,
            albedo: None,
            albedo_gen: 0,
            refined: None,
            shown: None,
            textures: LayerTextures::default(),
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
            lut: SrgbLut::default(),
            preview_pool: preview_pool(),
            composite_at: None,
            sphere_rect: None,
            drag: None,
            last_placement_input: None,
            last_exported: None,
            stats: Stats::default(),
            shortcuts_open: false,
            shadow_tool: config.shadow_tool,
            shadow_rect: None,
            shown_full: false,
            pane_scale: 1.0,
            overlays: HashMap::new(),
            overlay_region: None,
            gpu_target: None,
            gpu_frame: None,
            shadow_cast: preview::ShadowCast::default(),
            shadow_stale: false,
            display_pass: None,
            first_preview: None,
            dirty: None,
            config,
        }
    }

    // ----- queries (tests, bench, screenshots) -----

    /// Whether any job runs, the placement waits for analysis, re-shading
    /// is pending, or the panes still show a pane-scale preview.
    #[must_use]
    pub fn is_busy(&self) -> bool {
        self.jobs.any() || !self.started || self.preview_busy()
    }

    /// Work on the live preview: scheduling an analysis, the display pass,
    /// the re-shader and the shadow caster.
    fn preview_busy(&self) -> bool {
        self.placement_pending()
            || self.refinement_pending()
            || self.reshade_pending()
            || (self.shown.is_some() && !self.shown_full)
            || self.display_pass.is_some()
            || self.shadow_casting()
            || self.shadow_stale
    }

    /// Whether the drag frames' shadow for a newer light is being cast
    /// (the panes show the last one until it lands).
    #[must_use]
    pub fn shadow_casting(&self) -> bool {
        self.shadow_cast.casting()
    }

    /// Whether the preview shown has an older light's shadow (it is drawn
    /// again when the newer cast lands).
    #[must_use]
    pub fn shadow_stale(&self) -> bool {
        self.shadow_stale
    }

    /// Whether the shown analysis is the working-size one and its
    /// refinement has not run (or waits for the re-shading worker).
    fn refinement_pending(&self) -> bool {
        self.refining.is_some()
            || self
                .placed
                .as_ref()
                .is_some_and(|p| !p.full_resolution && self.refine_requested != Some(p.id))
    }

    /// Whether the light can be dragged on the analysed scene: the background
    /// and the object are analysed and the relit object is on screen (the
    /// "first edit" moment of `--bench-open`; refinements may still run).
    #[must_use]
    pub fn is_editable(&self) -> bool {
        self.scene.is_some()
            && (self.object.is_none()
                || (self.shown.is_some()
                    && self.placed.as_ref().map(|p| p.placement) == Some(self.edit.placement)))
    }

    /// Whether the object's analysis on screen was made at the display
    /// resolution (`false`: the working-size pass, a refinement follows);
    /// `None` before one is shown.
    #[must_use]
    pub fn analysed_at_display_resolution(&self) -> Option<bool> {
        self.placed.as_ref().map(|p| p.full_resolution)
    }

    /// Stage timings of the last background jobs that finished, oldest first.
    #[must_use]
    pub fn job_log(&self) -> &[(JobKind, super::worker::JobTiming)] {
        &self.jobs.log
    }

    /// Whether everything is loaded, analysed and shown (the screenshot moment).
    #[must_use]
    pub fn is_ready(&self) -> bool {
        !self.is_busy() && self.scene.is_some() && (self.object.is_none() || self.shown.is_some())
    }

    fn placement_pending(&self) -> bool {
        self.scene.is_some()
            && self.object.is_some()
            && self.placed.as_ref().map(analysed_key) != Some(self.analysis_key())
            && self.requested_placement != Some(self.analysis_key())
    }

    /// What an analysis of the object depends on besides the inputs: the
    /// edit's placement and fine-shading share.
    fn analysis_key(&self) -> AnalysisKey {
        (self.edit.placement, self.edit.fine_shading)
    }

    /// The fine-shading share the shown analysis was made with (outer
    /// `None`: no analysis yet; inner `None`: the decomposition's default),
    /// for the GUI tests.
    #[must_use]
    pub fn analysed_fine_shading(&self) -> Option<Option<f32>> {
        self.placed.as_ref().map(|p| p.fine_shading)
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

    /// Size of the background as loaded (full resolution).
    #[must_use]
    pub fn full_size(&self) -> Option<[usize; 2]> {
        self.scene
            .as_ref()
            .map(|s| [s.full.width(), s.full.height()])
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

    fn ctx_clone(&self) -> Repaint {
        self.repaint.clone()
    }

    /// Opens a background (in a worker); errors are shown and keep the session.
    pub fn open_background(&mut self, source: Source) {
        self.load_background(source, LoadIntent::default());
    }

    fn load_background(&mut self, source: Source, intent: LoadIntent) {
        let ctx = self.ctx_clone();
        let (stages, opts) = (self.config.stages.clone(), self.config.options);
        let (dmax, demo) = (self.config.display_max, self.config.demo_size);
        let name = match &source {
            Source::Demo => "Generating the demo room".to_owned(),
            Source::File { path, .. } => format!("Analysing background {}", file_name(path)),
        };
        let job = Job::spawn(name, session::SCENE_STAGES, ctx, move |jc| {
            let scene = session::load_scene(jc, &source, &stages, &opts, dmax, demo)?;
            Ok(JobOutput::Scene { scene, intent })
        });
        self.jobs.start(JobKind::Scene, job);
    }

    /// Opens an object (image + optional mask) in a worker.
    pub fn open_object(&mut self, source: Source) {
        self.load_object(source, LoadIntent::default());
    }

    fn load_object(&mut self, source: Source, intent: LoadIntent) {
        let ctx = self.ctx_clone();
        let opts = self.config.options;
        let demo = self.config.demo_size;
        let name = match &source {
            Source::Demo => "Generating the demo object".to_owned(),
            Source::File { path, .. } => format!("Loading object {}", file_name(path)),
        };
        let job = Job::spawn(name, session::OBJECT_STAGES, ctx, move |jc| {
            let object = session::load_object(jc, &source, &opts, demo)?;
            Ok(JobOutput::Object { object, intent })
        });
        self.jobs.start(JobKind::Object, job);
    }

    /// Opens a mask for the current object's image.
    pub fn open_mask(&mut self, mask: PathBuf) {
        match self.object.as_ref().and_then(|o| o.path.clone()) {
            Some(path) => self.load_object(
                Source::File {
                    path,
                    mask: Some(mask),
                },
                LoadIntent {
                    keep_placement: true,
                    from_project: false,
                },
            ),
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
        self.light_from_estimate = false;
        // The saved light stays the estimate if it was one (same result as before saving).
        self.estimated_light = (p.light_origin == LightOrigin::Estimated).then_some(p.edit.light);
        let intent = LoadIntent {
            keep_placement: true,
            from_project: true,
        };
        let bg = p
            .background
            .map_or(Source::Demo, |path| Source::File { path, mask: None });
        let obj = p.object.map_or(Source::Demo, |path| Source::File {
            path,
            mask: p.mask.clone(),
        });
        self.load_background(bg, intent);
        self.load_object(obj, intent);
    }

    // ----- autosave and recovery -----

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
        // The edit shown; before the first one, the export resolves the controls itself.
        let albedo_edit = self.albedo.as_ref().map(|(_, _, a)| a.edit);
        let req = ExportRequest {
            target,
            scene,
            object,
            edit: self.edit,
            light_origin: self.light_origin(),
            albedo_edit,
            stages: self.config.stages.clone(),
            opts: Options {
                fine_shading: self.edit.fine_shading,
                ..self.config.options
            },
        };
        let name = match &req.target {
            ExportTarget::Composite { path, .. } => format!("Exporting {}", file_name(path)),
            ExportTarget::Layers { dir } => format!("Exporting layers to {}", dir.display()),
        };
        let job = Job::spawn(name, session::EXPORT_STAGES, self.ctx_clone(), move |jc| {
            Ok(JobOutput::Exported(session::export(jc, &req)?))
        });
        self.jobs.start(JobKind::Export, job);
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
        self.jobs.cancel_all();
        // Do not restart the analysis that was just cancelled.
        self.requested_placement = Some(self.analysis_key());
        self.notes.push("cancelled".into());
    }

    /// Runs the live preview in a shader drawing into `target` (the wgpu
    /// renderer's format), or on the CPU at the panes' scale (`None`, the default).
    pub fn set_gpu_target(&mut self, target: Option<GpuTarget>) {
        self.gpu_target = target.filter(|_| !self.config.cpu_preview);
        self.gpu_frame = None;
    }

    // ----- the frame -----

    /// Starts the session's work: the recovery check and the inputs' jobs.
    /// The window calls it before it opens, so decoding and analysis overlap
    /// the window's creation; otherwise the first frame does. Runs once.
    pub fn start(&mut self) {
        if self.started {
            return;
        }
        self.started = true;
        match self.autosave.check() {
            Recovery::Nothing => {}
            Recovery::Offer(r) => self.recovery = Some(r),
            Recovery::SetAside { message } => self.notes.push(message),
        }
        if let Some(p) = self.config.project.clone() {
            self.open_project(&p);
            if self.jobs.is_running(JobKind::Scene) {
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
        for (kind, result) in self.jobs.poll() {
            match result {
                Ok(JobOutput::Scene { scene, intent }) => self.scene_loaded(scene, intent),
                Ok(JobOutput::Object { object, intent }) => {
                    self.object_loaded(ctx, object, intent);
                }
                Ok(JobOutput::Placed(placed, preview)) => {
                    self.set_placed(placed);
                    self.first_preview = preview;
                }
                Ok(JobOutput::Refined(placed)) => {
                    // Shown when the worker answers for it; dropped if the object moved.
                    if self.placed.as_ref().map(analysed_key) == Some(analysed_key(&placed)) {
                        self.refining = Some(placed);
                    }
                }
                Ok(JobOutput::Exported(path)) => {
                    self.notes.push(format!("exported {}", path.display()));
                    self.last_exported = Some(path);
                }
                Err(e) if kind == JobKind::Place && !is_cancelled(&e) => {
                    self.errors.push(format!("{e:#}"));
                    // Keep the last good analysis; go back to its placement.
                    if let Some(p) = &self.placed {
                        self.edit.placement = p.placement;
                        self.edit.fine_shading = p.fine_shading;
                        self.history.rebase(self.edit);
                    }
                }
                Err(e) => self.job_error(e),
            }
        }
        if let Some(res) = self.reshade.poll() {
            if self
                .refining
                .as_ref()
                .is_some_and(|r| r.id == res.object_id)
            {
                if let Some(r) = self.refining.take() {
                    self.set_placed(r);
                }
            }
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

    fn scene_loaded(&mut self, scene: SceneData, intent: LoadIntent) {
        self.notes.extend(scene.analysis.warnings.iter().cloned());
        if let Some(p) = &scene.path {
            self.recent.push(RecentEntry {
                kind: RecentKind::Background,
                path: absolute(p),
                mask: None,
            });
        }
        self.set_scene(scene, intent);
    }

    fn object_loaded(&mut self, ctx: &egui::Context, object: ObjectSource, intent: LoadIntent) {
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
        self.new_inputs(intent.keep_placement);
    }

    fn job_error(&mut self, e: anyhow::Error) {
        if !is_cancelled(&e) {
            self.errors.push(format!("{e:#}"));
        }
    }

    /// New object or background: default placement (unless `keep`: a
    /// project, a new mask or a same-size background keeps it) and a fresh history.
    fn new_inputs(&mut self, keep: bool) {
        if !keep {
            self.reset_placement();
        }
        self.requested_placement = None;
        self.placed = None;
        self.refining = None;
        self.refine_requested = None;
        self.jobs.cancel(JobKind::Refine);
        self.shown = None;
        self.clear_overlays();
        self.history.reset(self.edit);
    }

    fn set_scene(&mut self, scene: SceneData, intent: LoadIntent) {
        self.dirty = None;
        // Made when a pane draws them or one a frame (twelve at once cost
        // that frame 80-157 ms of CPU under a software rasteriser).
        self.textures.reset(&scene.images, texture_options());
        let same_size = self.scene.as_ref().is_some_and(|s| {
            (s.full.width(), s.full.height()) == (scene.full.width(), scene.full.height())
        });
        self.scene = Some(Arc::new(scene));
        self.new_inputs(same_size || intent.keep_placement);
        // A project's background keeps the project's light; any other takes the estimate.
        self.light_from_estimate = !intent.from_project;
    }

    fn set_placed(&mut self, mut placed: Placed) {
        // Only the regions that change are written: the last object's (and
        // its shadow's) back to the scene's pixels, then the new object's
        // crop (a whole-texture upload of every layer cost a frame >50 ms).
        let rect = placed.analysis.rect;
        if let Some(old) = self.dirty.take() {
            // The new blocks cover `rect` in their layers: there only the old
            // region outside it needs the scene's pixels again.
            let covered: Vec<Layer> = placed.images.keys().copied().collect();
            self.restore_region(old, rect, &covered);
        }
        let at = [rect.x, rect.y];
        // Moved into the textures, not copied (they are not needed after).
        for (layer, img) in placed.images.drain() {
            self.textures.write(TextureKey::Layer(layer), at, img);
        }
        self.mark_dirty(rect);
        if self.light_from_estimate {
            self.light_from_estimate = false;
            self.edit.light = LightEdit::from_light(&placed.estimate);
            self.estimated_light = Some(self.edit.light);
            self.history.rebase(self.edit);
        }
        self.placed = Some(placed);
        self.shown = None;
        self.clear_overlays();
        // The old shadow's region was restored with the rest.
        self.shadow_rect = None;
    }

    /// Writes the scene's display pixels back into every layer texture over
    /// `r`, except, in the `covered` layers, inside `rect` (about to be
    /// overwritten by a new placement's blocks).
    fn restore_region(&mut self, r: Rect, rect: Rect, covered: &[Layer]) {
        let Some(scene) = &self.scene else { return };
        for (layer, base) in &scene.images {
            let key = TextureKey::Layer(*layer);
            let parts = if covered.contains(layer) {
                r.minus(rect)
            } else {
                vec![r]
            };
            for part in parts {
                let block = session::crop_image(base, part);
                if block.width() > 0 && block.height() > 0 {
                    self.textures.write(key, [part.x, part.y], block);
                }
            }
        }
    }

    /// Notes that the textures differ from the scene's images over `r`.
    pub(super) fn mark_dirty(&mut self, r: Rect) {
        self.dirty = Some(self.dirty.map_or(r, |d| union(d, r)));
    }

    /// Starts the object analysis when the placement changed and settled.
    fn schedule_analysis(&mut self, gesture: bool) {
        let (Some(scene), Some(object)) = (self.scene.clone(), self.object.clone()) else {
            return;
        };
        if gesture || self.jobs.is_running(JobKind::Scene) || self.jobs.is_running(JobKind::Object)
        {
            return;
        }
        let key = self.analysis_key();
        if self.placed.as_ref().map(analysed_key) == Some(key) {
            self.schedule_refinement(scene, object);
            return;
        }
        if self.requested_placement == Some(key) {
            return;
        }
        self.requested_placement = Some(key);
        // A refinement of the old placement is of no use any more.
        self.jobs.cancel(JobKind::Refine);
        self.refining = None;
        let working = Some(self.config.working_size);
        self.spawn_analysis(JobKind::Place, scene, object, key, working, None);
    }

    /// Analyses a resting working-size placement again at the display
    /// resolution. It keeps the quick pass's light estimate, so the light
    /// does not jump when the refinement is shown.
    fn schedule_refinement(&mut self, scene: Arc<SceneData>, object: Arc<ObjectSource>) {
        let Some(placed) = &self.placed else { return };
        // After the quick pass is on screen and re-shaded: the refinement
        // would otherwise compete with that first preview for the cores.
        if placed.full_resolution
            || self.refine_requested == Some(placed.id)
            || self.jobs.is_running(JobKind::Place)
            || self.shown.is_none()
            || self.reshade_pending()
        {
            return;
        }
        self.refine_requested = Some(placed.id);
        let (key, estimate) = (analysed_key(placed), placed.estimate);
        self.spawn_analysis(JobKind::Refine, scene, object, key, None, Some(estimate));
    }

    /// Starts the object's analysis at `key`'s placement and fine-shading
    /// share as the job of `kind` (`Place`: at the `working` size first;
    /// `Refine`: at the display resolution, keeping `estimate`).
    fn spawn_analysis(
        &mut self,
        kind: JobKind,
        scene: Arc<SceneData>,
        object: Arc<ObjectSource>,
        key: AnalysisKey,
        working: Option<usize>,
        estimate: Option<crate::light::Light>,
    ) {
        let id = self.next_object_id;
        self.next_object_id += 1;
        let (p, fine_shading) = key;
        let stages = self.config.stages.clone();
        let opts = Options {
            fine_shading,
            ..self.config.options
        };
        let name = match kind {
            JobKind::Refine => "Refining the object at display resolution",
            _ => "Analysing the object",
        };
        // The CPU preview's first pass for the light this placement will
        // be shown under (the estimate, unless the user's light stands).
        let first =
            (kind == JobKind::Place && self.gpu_target.is_none()).then(|| FirstPreviewRequest {
                light: (!self.light_from_estimate).then_some(self.edit.light),
                shadow: self.edit.shadow,
                scale: self.cpu_preview_scale(),
                lut: self.lut.clone(),
            });
        let job = Job::spawn(name, session::PLACE_STAGES, self.ctx_clone(), move |jc| {
            let placed =
                session::analyse_placed(jc, id, &scene, &object, p, &stages, &opts, working)?;
            Ok(match estimate {
                Some(estimate) => JobOutput::Refined(Placed { estimate, ..placed }),
                None => {
                    let preview = first
                        .and_then(|r| FirstPreview::compute(&placed, &scene, r))
                        .map(Box::new);
                    JobOutput::Placed(placed, preview)
                }
            })
        });
        self.jobs.start(kind, job);
    }

    // ----- dialogs (rfd returns None without a portal; nothing happens then) -----

    /// One frame of the whole editor into `ui` (eframe's `App::ui` and the test harness call this).
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.repaint.attach(&ctx);
        self.start();
        self.stats.frame_parts.clear();
        self.textures.begin_frame();
        let t = Instant::now();
        self.poll_jobs(&ctx);
        self.stats.part("results landing", t);
        self.handle_shortcuts(&ctx);

        egui::Panel::top("relight-menu").show(ui, |ui| self.menu_ui(ui));
        egui::Panel::bottom("relight-status").show(ui, |ui| self.status_ui(ui));
        let info = ControlsInfo {
            estimate: self.estimate(),
            shading_gain: self.placed.as_ref().map_or(1.0, |p| p.shading_gain),
            albedo_estimate: self.albedo.as_ref().map(|a| a.2.estimate),
            albedo_default_parts: self.config.stages.albedo.default_parts(
                self.placed
                    .as_ref()
                    .is_some_and(|p| p.analysis.intrinsic.tint.is_some()),
            ),
            has_object: self.object.is_some(),
            fine_shading_default: self.placed.as_ref().map_or(0.0, |p| {
                crate::fine_shading::default_share(&p.analysis.intrinsic)
            }),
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
                        parts: self.edit.albedo.parts,
                        ..AlbedoControls::default()
                    }
                }
            }
        }
        self.schedule_reshade();
        let t = Instant::now();
        // While a pointer is down (a light drag, a slider) the preview is
        // computed at the panes' scale; once it is up, at display resolution.
        let live = ctx.input(|i| i.pointer.any_down());
        self.update_preview(&ctx, live);
        self.stats.part("live preview", t);
        let t = Instant::now();
        // No fill: the panes cover the central area but for their 2 px
        // gaps, which show the window's clear colour ([`CLEAR`]); a software
        // rasteriser (lavapipe, llvmpipe) shades every filled pixel, and
        // this fill was a million of them a frame.
        let central = egui::CentralPanel::default()
            .frame(egui::Frame::new())
            .show(ui, |ui| {
                self.panes_ui(ui);
                ui.max_rect()
            })
            .inner;
        self.stats.part("panes", t);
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
            // At rest a frame of its own only advances the progress display:
            // every job, re-shade, display pass and shadow cast asks for one
            // when its result is ready. Under a software rasteriser a frame
            // costs the cores that work needs (llvmpipe drew 43-45% of both
            // cores' time in `--bench-open` runs that repainted every 100 ms
            // and at every job stage). While placement input settles, frames
            // keep coming so the analysis starts on time.
            ctx.request_repaint_after(Duration::from_millis(if resting { 250 } else { 30 }));
        }
        // Layer textures no pane has drawn yet: one a frame, on the frames
        // that come anyway while busy, on frames of their own at rest.
        if self.textures.upload_next(&ctx) && !self.is_busy() {
            ctx.request_repaint_after(Duration::from_millis(100));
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

impl eframe::App for EditorApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        EditorApp::ui(self, ui);
    }
}
