//! The interactive editor (DESIGN §6): an eframe/egui front end over the
//! pipeline. Panes of the intrinsic layers, a light sphere, live Lambertian
//! preview with the re-shading stage in a worker, albedo controls, undo,
//! projects, export. [`EditorApp`] runs headless in tests; [`run_native`]
//! opens the window.

pub mod app;
pub mod autosave;
pub mod bench;
pub mod bench_open;
pub mod commands;
pub mod controls;
pub mod demo;
pub mod gpu_preview;
pub mod history;
pub mod jobs;
pub mod light_sphere;
pub mod panes;
pub mod render;
pub mod session;
pub mod worker;

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use eframe::egui;

// The editable state and project files are the library's (no GUI needed to
// read or fuzz them); the editor's modules keep their old paths.
pub use crate::{edit, project};

pub use app::{EditorApp, EditorConfig};
/// The renderer a window opens with ([`RendererChoice::resolve`]).
pub use eframe::Renderer;

/// What the window does besides being an editor.
#[derive(Clone, Debug, Default)]
pub struct Automation {
    /// Write the window to this PNG once the scene is ready, then close.
    pub screenshot: Option<PathBuf>,
    /// Run the scripted light drag and print its figures, then close.
    pub bench_drag: bool,
    /// Time the opening from this instant (the process start) to the first
    /// edit and a re-analysis, print the figures, then close.
    pub bench_open: Option<Instant>,
    /// When the editor's stages (and their models) were ready, for `bench_open`.
    pub stages_ready: Option<Instant>,
}

/// Which eframe renderer draws the window.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum RendererChoice {
    /// wgpu on a hardware GPU; OpenGL (glow) when wgpu's adapter is a
    /// software rasteriser or when wgpu finds none (relight builds wgpu
    /// without its GL backend, so a GL-only machine draws through glow). Measured under Xvfb on 2 cores: an empty
    /// 1440x900 frame costs 150 ms with wgpu on Vulkan lavapipe and 21 ms
    /// with glow on Mesa's llvmpipe; four 1600 px images, 280-330 ms vs 47 ms.
    #[default]
    Auto,
    /// wgpu (Vulkan, Metal, DX12 or GL, as wgpu picks).
    Wgpu,
    /// OpenGL through glow.
    Glow,
}

impl RendererChoice {
    /// The renderer to open the window with (`Auto` asks wgpu for its
    /// adapter first: a few tens of milliseconds).
    #[must_use]
    pub fn resolve(self) -> eframe::Renderer {
        match self {
            RendererChoice::Wgpu => eframe::Renderer::Wgpu,
            RendererChoice::Glow => eframe::Renderer::Glow,
            RendererChoice::Auto => match wgpu_adapter_type() {
                Some(t) if t != eframe::wgpu::DeviceType::Cpu => eframe::Renderer::Wgpu,
                _ => eframe::Renderer::Glow,
            },
        }
    }
}

/// The kind of wgpu's default adapter (honouring `WGPU_BACKEND`): `Cpu`
/// for a software rasteriser such as lavapipe; `None` when there is none.
fn wgpu_adapter_type() -> Option<eframe::wgpu::DeviceType> {
    use eframe::wgpu;
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default()))
        .ok()
        .map(|a| a.get_info().device_type)
}

type Outcome = Arc<Mutex<Option<Result<String, String>>>>;

struct NativeApp {
    app: EditorApp,
    automation: Automation,
    ready_frames: usize,
    screenshot_requested: bool,
    outcome: Outcome,
    bench: Option<bench::BenchDrag>,
    bench_open: Option<bench_open::BenchOpen>,
    started: Instant,
}

impl eframe::App for NativeApp {
    fn clear_color(&self, _visuals: &egui::Visuals) -> [f32; 4] {
        app::CLEAR.to_normalized_gamma_f32()
    }

    fn on_exit(&mut self, _gl: Option<&eframe::glow::Context>) {
        // The session is saved as having ended cleanly: nothing is offered next time.
        self.app.quit();
    }

    fn raw_input_hook(&mut self, _ctx: &egui::Context, raw: &mut egui::RawInput) {
        if let Some(b) = &mut self.bench {
            b.input_hook(&mut self.app, raw);
        }
    }

    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let t0 = Instant::now();
        self.app.ui(ui);
        let dt = t0.elapsed();
        let ctx = ui.ctx().clone();
        let finished = self.outcome.lock().map(|o| o.is_some()).unwrap_or(true);
        if finished {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        let cpu = frame.info().cpu_usage;
        // `--bench-drag` drives the pointer every frame, so it asks for the
        // next one; `--bench-open` leaves the frames to the editor (what a
        // user with a still pointer gets) and asks only while it waits for
        // the editor to settle and moves the object.
        let bench = if let Some(b) = &mut self.bench_open {
            let wants_frame = b.after_frame(&mut self.app, dt, cpu);
            Some((
                bench_outcome(b.done(), b.timed_out(), || b.table(&self.app)),
                wants_frame,
            ))
        } else if let Some(b) = &mut self.bench {
            b.after_frame(&mut self.app, dt, cpu);
            Some((
                bench_outcome(b.done(), b.timed_out(), || b.table(self.app.display_size())),
                true,
            ))
        } else {
            None
        };
        if let Some((result, wants_frame)) = bench {
            let finished = result.is_some();
            if let (Some(r), Ok(mut o)) = (result, self.outcome.lock()) {
                *o = Some(r);
            }
            if wants_frame || finished {
                ctx.request_repaint();
            }
            return;
        }
        if let Some(path) = self.automation.screenshot.clone() {
            if self.app.is_ready() {
                self.ready_frames += 1;
            } else {
                self.ready_frames = 0;
            }
            if self.ready_frames >= 5 && !self.screenshot_requested {
                self.screenshot_requested = true;
                let outcome = self.outcome.clone();
                let c2 = ctx.clone();
                ctx.request_screenshot(move |img| {
                    let r = save_color_image(&img, &path)
                        .map(|()| format!("wrote {}", path.display()))
                        .map_err(|e| format!("{e:#}"));
                    if let Ok(mut o) = outcome.lock() {
                        *o = Some(r);
                    }
                    c2.request_repaint();
                });
            }
            if self.started.elapsed() > Duration::from_secs(600) {
                if let Ok(mut o) = self.outcome.lock() {
                    *o = Some(Err("the scene was not ready within 10 minutes".into()));
                }
            }
            ctx.request_repaint_after(Duration::from_millis(50));
        }
    }
}

/// A bench's outcome: its table once done, an error with the table so far
/// once timed out, nothing while it runs.
fn bench_outcome(
    done: bool,
    timed_out: bool,
    table: impl FnOnce() -> String,
) -> Option<Result<String, String>> {
    if done {
        Some(Ok(table()))
    } else if timed_out {
        Some(Err(format!("bench timed out\n{}", table())))
    } else {
        None
    }
}

/// Writes an RGBA screenshot as PNG (atomically).
pub fn save_color_image(img: &egui::ColorImage, path: &std::path::Path) -> anyhow::Result<()> {
    let raw: Vec<u8> = img
        .pixels
        .iter()
        .flat_map(|c| c.to_srgba_unmultiplied())
        .collect();
    let buf = image::RgbaImage::from_raw(img.width() as u32, img.height() as u32, raw)
        .ok_or_else(|| anyhow::anyhow!("screenshot size mismatch"))?;
    crate::export::save_dynamic(
        &image::DynamicImage::ImageRgba8(buf),
        path,
        image::ImageFormat::Png,
    )?;
    Ok(())
}

/// Opens the editor window; returns when it closes. With automation, the
/// returned text is the screenshot note or the bench table.
pub fn run_native(
    config: EditorConfig,
    automation: Automation,
    window_size: [f32; 2],
    renderer: Renderer,
) -> anyhow::Result<Option<String>> {
    let mut app = EditorApp::new(config);
    // Decoding and analysing the inputs overlaps the window's creation.
    app.start();
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("relight")
            .with_inner_size(window_size)
            .with_min_inner_size([640.0, 400.0])
            .with_drag_and_drop(true),
        renderer,
        ..Default::default()
    };
    let outcome: Outcome = Arc::new(Mutex::new(None));
    let automated =
        automation.screenshot.is_some() || automation.bench_drag || automation.bench_open.is_some();
    let native = NativeApp {
        app,
        bench: automation.bench_drag.then(bench::BenchDrag::default),
        bench_open: automation
            .bench_open
            .map(|t| bench_open::BenchOpen::new(t).with_models_loaded(automation.stages_ready)),
        automation,
        ready_frames: 0,
        screenshot_requested: false,
        outcome: outcome.clone(),
        started: Instant::now(),
    };
    eframe::run_native(
        "relight",
        options,
        Box::new(move |cc| {
            let mut native = native;
            // The wgpu renderer draws the live preview in a shader.
            let target = cc
                .wgpu_render_state
                .as_ref()
                .map(|rs| gpu_preview::GpuTarget {
                    format: rs.target_format,
                });
            native.app.set_gpu_target(target);
            Ok(Box::new(native))
        }),
    )
    .map_err(|e| {
        anyhow::anyhow!("cannot open the editor window ({e}); it needs a display (X11 or Wayland)")
    })?;
    let result = outcome.lock().ok().and_then(|mut o| o.take());
    match (automated, result) {
        (false, _) => Ok(None),
        (true, Some(Ok(s))) => Ok(Some(s)),
        (true, Some(Err(e))) => Err(anyhow::anyhow!(e)),
        (true, None) => Err(anyhow::anyhow!(
            "the window closed before the scene was ready"
        )),
    }
}
