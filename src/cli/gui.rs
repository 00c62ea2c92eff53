//! `relight gui` (and `relight` with no arguments): the editor.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use relight::gui::{run_native, Automation, EditorConfig, RendererChoice};
use relight::infer::StageSetup;

/// Flags of `relight gui`.
#[derive(Debug, Args)]
pub struct GuiArgs {
    /// Background photo (default: the built-in demo room).
    #[arg(long, value_name = "F")]
    pub bg: Option<PathBuf>,
    /// Object photo with alpha, or with --mask (default: the built-in demo ball).
    #[arg(long, value_name = "F")]
    pub fg: Option<PathBuf>,
    /// Mask of the object photo (default: its alpha, else mask.* beside it).
    #[arg(long, value_name = "F", requires = "fg")]
    pub mask: Option<PathBuf>,
    /// Project file to open (.relight.json) instead of --bg/--fg.
    #[arg(long, value_name = "P", conflicts_with_all = ["bg", "fg"])]
    pub project: Option<PathBuf>,
    /// Write the window to this PNG once the scene is analysed and shown, then exit.
    #[arg(long, value_name = "PATH")]
    pub screenshot: Option<PathBuf>,
    /// Scripted light drag on a 1 MP demo composite; prints frame times and the
    /// latency to the refined result, then exits.
    #[arg(long, conflicts_with = "bench_open")]
    pub bench_drag: bool,
    /// Time from launch to the first edit (the light draggable on the analysed
    /// scene) and a re-analysis after moving the object; prints the figures and
    /// each job's stage timings, then exits. Without --bg/--fg: a 2000x1333 demo.
    #[arg(long, conflicts_with_all = ["project", "screenshot"])]
    pub bench_open: bool,
    /// Start with the shadow tool on (drags in the composite pane move the shadow's tip).
    #[arg(long)]
    pub shadow_tool: bool,
    /// Window size in logical pixels.
    #[arg(long, value_name = "WxH", default_value = "1600x1000", value_parser = parse_size)]
    pub window: [f32; 2],
    /// What draws the window: auto (wgpu on a GPU, OpenGL when wgpu's only
    /// adapter is a software rasteriser such as lavapipe), wgpu or glow.
    #[arg(long, value_enum, default_value_t = RendererChoice::Auto)]
    pub renderer: RendererChoice,
    /// Compute the live preview on the CPU at the panes' scale even when the
    /// window draws with wgpu (which otherwise runs it in a shader).
    #[arg(long)]
    pub cpu_preview: bool,
}

impl GuiArgs {
    /// No files, default window: the demo scene.
    #[must_use]
    pub fn default_window() -> Self {
        Self {
            bg: None,
            fg: None,
            mask: None,
            project: None,
            screenshot: None,
            bench_drag: false,
            bench_open: false,
            shadow_tool: false,
            window: [1600.0, 1000.0],
            renderer: RendererChoice::Auto,
            cpu_preview: false,
        }
    }
}

fn parse_size(s: &str) -> Result<[f32; 2], String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WxH, got '{s}'"))?;
    let p = |v: &str| {
        v.trim()
            .parse::<f32>()
            .ok()
            .filter(|v| (200.0..=8000.0).contains(v))
            .ok_or_else(|| format!("'{v}' is not a size in [200, 8000]"))
    };
    Ok([p(w)?, p(h)?])
}

/// The backend label for the status bar: the inference backend when a model
/// slot started one, else the built-in (non-learned) stages on the CPU.
#[must_use]
pub fn backend_label() -> String {
    if relight::infer::backend::active().is_some() {
        relight::infer::backend_label()
    } else {
        "built-in stages (CPU), no ONNX model".into()
    }
}

/// The window's renderer, chosen on a thread of its own: `auto` asks wgpu
/// for its adapter (starting Vulkan takes tens of milliseconds, more under
/// a software driver), which can overlap the models' loading.
pub struct PendingRenderer(std::thread::JoinHandle<relight::gui::Renderer>);

impl PendingRenderer {
    /// Starts choosing the renderer for `choice`.
    #[must_use]
    pub fn start(choice: RendererChoice) -> Self {
        Self(std::thread::spawn(move || choice.resolve()))
    }

    /// The renderer (glow, should the query's thread have failed).
    fn get(self) -> relight::gui::Renderer {
        self.0.join().unwrap_or(relight::gui::Renderer::Glow)
    }
}

/// Opens the editor.
#[allow(clippy::print_stdout)]
pub fn run(
    args: &GuiArgs,
    setup: &StageSetup,
    _verbose: bool,
    renderer: PendingRenderer,
) -> Result<()> {
    let stages_ready = std::time::Instant::now();
    let mut config = EditorConfig {
        background: args.bg.clone(),
        object: args.fg.clone(),
        mask: args.mask.clone(),
        project: args.project.clone(),
        backend_label: backend_label(),
        stages: setup.stages.clone(),
        recent_path: relight::gui::project::RecentFiles::default_path(),
        autosave_path: relight::gui::autosave::Autosave::default_path(),
        shadow_tool: args.shadow_tool,
        cpu_preview: args.cpu_preview,
        ..EditorConfig::default()
    };
    if args.bench_drag {
        // A 1 MP demo composite (1224 x 816), nothing persisted.
        config.demo_size = (1224, 816);
        config.background = None;
        config.object = None;
        config.project = None;
        config.recent_path = None;
    }
    if args.bench_open {
        // The 2000x1333 background unless files are given; nothing persisted.
        config.demo_size = (2000, 1333);
        config.recent_path = None;
    }
    if args.bench_drag || args.bench_open || args.screenshot.is_some() {
        // Automated runs leave the user's session alone.
        config.autosave_path = None;
    }
    let automation = Automation {
        screenshot: args.screenshot.clone(),
        bench_drag: args.bench_drag,
        bench_open: args.bench_open.then(|| {
            super::LAUNCHED
                .get()
                .copied()
                .unwrap_or_else(std::time::Instant::now)
        }),
        stages_ready: Some(stages_ready),
    };
    if let Some(text) = run_native(config, automation, args.window, renderer.get())? {
        println!("{text}");
    }
    Ok(())
}

/// Whether a display server is reachable (the editor needs one).
#[must_use]
pub fn has_display() -> bool {
    ["DISPLAY", "WAYLAND_DISPLAY"]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|s| !s.is_empty()))
}
