//! `relight gui --bench-drag`: a scripted light drag in the real window.
//!
//! For each scenario the script waits until the scene is analysed and shown,
//! presses on the light sphere, drags round a circle for [`DRAG_FRAMES`]
//! frames (one pointer event per frame), releases, and waits until the
//! refined result for the last light is on screen. It reports the live
//! preview's cost per drag frame (the fast path: Lambertian shading,
//! recombination, display encoding, texture upload), the whole UI pass, the
//! frame-to-frame interval (rendering included), and the latency from the
//! last drag event to the refined result being shown.

use std::time::{Duration, Instant};

use eframe::egui::{self, Pos2, Vec2};

use super::app::EditorApp;

/// Drag frames per scenario.
pub const DRAG_FRAMES: usize = 120;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    WaitReady(usize),
    Dragging(usize),
    WaitRefined,
    Done,
}

/// One scenario's figures.
#[derive(Clone, Debug)]
pub struct Row {
    pub scenario: &'static str,
    pub crop: (usize, usize),
    pub preview_ms: Vec<f64>,
    pub ui_ms: Vec<f64>,
    pub interval_ms: Vec<f64>,
    /// eframe's CPU time of the previous frame: UI pass, tessellation and
    /// paint submission, without the waits for the swapchain and present.
    pub frame_cpu_ms: Vec<f64>,
    pub refine_latency_ms: f64,
    /// Largest display region the shadow covered during the drag (pixels; 0: no shadow).
    pub shadow_px: usize,
    /// Smallest preview scale of the drag frames (output pixels per display pixel).
    pub preview_scale: f32,
    /// Whether the drag frames' preview was drawn by the GPU (a shader per pane).
    pub gpu: bool,
}

/// The bench's state machine, driven from the app's input hook and frame.
pub struct BenchDrag {
    phase: Phase,
    scenario: usize,
    last_event: Option<Instant>,
    last_frame: Option<Instant>,
    previews_before: usize,
    current: Option<Row>,
    /// Finished scenarios.
    pub rows: Vec<Row>,
    started: Instant,
}

const SCENARIOS: [&str; 2] = ["default placement", "object filling the frame"];

impl Default for BenchDrag {
    fn default() -> Self {
        Self {
            phase: Phase::WaitReady(0),
            scenario: 0,
            last_event: None,
            last_frame: None,
            previews_before: 0,
            current: None,
            rows: Vec::new(),
            started: Instant::now(),
        }
    }
}

fn pct(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * p).round() as usize]
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

impl BenchDrag {
    /// Whether every scenario ran.
    #[must_use]
    pub fn done(&self) -> bool {
        self.phase == Phase::Done
    }

    /// Gives up after this long (a broken setup must not hang CI scripts).
    #[must_use]
    pub fn timed_out(&self) -> bool {
        self.started.elapsed() > Duration::from_secs(900)
    }

    /// Injects this frame's pointer events.
    pub fn input_hook(&mut self, app: &mut EditorApp, raw: &mut egui::RawInput) {
        let Some(rect) = app.sphere_rect() else {
            return;
        };
        let c = rect.center();
        let r = rect.width() * 0.4;
        match self.phase {
            Phase::WaitReady(n) => {
                if app.is_ready() {
                    if n >= 3 {
                        self.phase = Phase::Dragging(0);
                        self.previews_before = app.stats.preview_times.len();
                        self.current = Some(Row {
                            scenario: SCENARIOS[self.scenario],
                            crop: app.preview_size().unwrap_or((0, 0)),
                            preview_ms: Vec::new(),
                            ui_ms: Vec::new(),
                            interval_ms: Vec::new(),
                            frame_cpu_ms: Vec::new(),
                            refine_latency_ms: f64::NAN,
                            shadow_px: 0,
                            preview_scale: 1.0,
                            gpu: false,
                        });
                        let start = c + Vec2::new(r, 0.0);
                        raw.events.push(egui::Event::PointerMoved(start));
                        raw.events.push(egui::Event::PointerButton {
                            pos: start,
                            button: egui::PointerButton::Primary,
                            pressed: true,
                            modifiers: egui::Modifiers::NONE,
                        });
                        self.last_frame = None;
                    } else {
                        self.phase = Phase::WaitReady(n + 1);
                    }
                } else {
                    self.phase = Phase::WaitReady(0);
                }
            }
            Phase::Dragging(i) => {
                let t = (i + 1) as f32 / DRAG_FRAMES as f32 * std::f32::consts::TAU;
                let pos = c + Vec2::new(t.cos(), t.sin() * 0.8) * r;
                raw.events.push(egui::Event::PointerMoved(pos));
                self.last_event = Some(Instant::now());
                if i + 1 >= DRAG_FRAMES {
                    raw.events.push(egui::Event::PointerButton {
                        pos,
                        button: egui::PointerButton::Primary,
                        pressed: false,
                        modifiers: egui::Modifiers::NONE,
                    });
                    self.phase = Phase::WaitRefined;
                } else {
                    self.phase = Phase::Dragging(i + 1);
                }
            }
            Phase::WaitRefined | Phase::Done => {
                let _ = Pos2::ZERO;
            }
        }
    }

    /// Called after each frame with the UI pass's duration and eframe's CPU
    /// time of the previous frame (`None` headless).
    pub fn after_frame(&mut self, app: &mut EditorApp, ui_time: Duration, frame_cpu: Option<f32>) {
        let now = Instant::now();
        if let Some(row) = &mut self.current {
            if matches!(self.phase, Phase::Dragging(_)) || self.phase == Phase::WaitRefined {
                if let Some(prev) = self.last_frame {
                    row.interval_ms.push((now - prev).as_secs_f64() * 1e3);
                }
                row.ui_ms.push(ui_time.as_secs_f64() * 1e3);
                if let Some(c) = frame_cpu {
                    row.frame_cpu_ms.push(f64::from(c) * 1e3);
                }
                let shadow = app.shadow_region().map_or(0, |r| r.width * r.height);
                row.shadow_px = row.shadow_px.max(shadow);
                if matches!(self.phase, Phase::Dragging(_)) && app.stats.preview_scale > 0.0 {
                    row.preview_scale = row.preview_scale.min(app.stats.preview_scale);
                    row.gpu |= app.stats.preview_gpu;
                }
            }
        }
        self.last_frame = Some(now);
        if self.phase != Phase::WaitRefined {
            return;
        }
        let latest = app.latest_reshade_generation();
        let Some((generation, shown_at)) = app.stats.refined_shown else {
            return;
        };
        let Some(last) = self.last_event else { return };
        if generation != latest || shown_at < last || app.is_busy() {
            return;
        }
        if let Some(mut row) = self.current.take() {
            row.refine_latency_ms = (shown_at - last).as_secs_f64() * 1e3;
            row.preview_ms = app.stats.preview_times[self.previews_before..]
                .iter()
                .map(|d| d.as_secs_f64() * 1e3)
                .collect();
            // The release frame and the wait afterwards are not drag frames.
            row.ui_ms.truncate(DRAG_FRAMES);
            row.interval_ms.truncate(DRAG_FRAMES.saturating_sub(1));
            row.frame_cpu_ms.truncate(DRAG_FRAMES);
            self.rows.push(row);
        }
        self.scenario += 1;
        if self.scenario >= SCENARIOS.len() {
            self.phase = Phase::Done;
            return;
        }
        // Next scenario: scale the object so it covers the whole frame.
        if let Some([w, h]) = app.display_size() {
            let p = &mut app.edit.placement;
            p.center = [w as f32 / 2.0, h as f32 / 2.0];
            p.scale *= 3.0;
            let _ = h;
        }
        self.phase = Phase::WaitReady(0);
    }

    /// The table of figures (Markdown).
    #[must_use]
    pub fn table(&self, display: Option<[usize; 2]>) -> String {
        let mut s = String::new();
        if let Some([w, h]) = display {
            s += &format!(
                "composite {w}x{h} ({:.2} MP), {DRAG_FRAMES} drag frames per scenario\n\n",
                (w * h) as f64 / 1e6
            );
        }
        s += "| scenario | crop recomputed | shadow region (largest) | live preview per drag frame (at scale; mean / p95 / max) | UI pass (mean / p95) | frame CPU (mean / p95) | frame interval (mean / p95) | last drag event -> refined result |\n";
        s += "|---|---|---|---|---|---|---|---|\n";
        for r in &self.rows {
            s += &format!(
                "| {} | {}x{} ({:.2} MP) | {} | {}: {:.1} / {:.1} / {:.1} ms | {:.1} / {:.1} ms | {:.1} / {:.1} ms | {:.1} / {:.1} ms | {:.1} ms |\n",
                r.scenario,
                r.crop.0,
                r.crop.1,
                (r.crop.0 * r.crop.1) as f64 / 1e6,
                if r.shadow_px == 0 {
                    "none".to_owned()
                } else {
                    format!("{:.2} MP", r.shadow_px as f64 / 1e6)
                },
                if r.gpu {
                    "GPU".to_owned()
                } else {
                    format!("{:.2}", r.preview_scale)
                },
                mean(&r.preview_ms),
                pct(&r.preview_ms, 0.95),
                pct(&r.preview_ms, 1.0),
                mean(&r.ui_ms),
                pct(&r.ui_ms, 0.95),
                mean(&r.frame_cpu_ms),
                pct(&r.frame_cpu_ms, 0.95),
                mean(&r.interval_ms),
                pct(&r.interval_ms, 0.95),
                r.refine_latency_ms
            );
        }
        s
    }
}
