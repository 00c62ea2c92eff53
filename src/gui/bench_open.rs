//! `relight gui --bench-open`: from launch to the first edit, in the real window.
//!
//! Times, from the process start, the first frame, the first frame that
//! shows the background, the first edit (the light can be dragged on the
//! analysed scene, [`EditorApp::is_editable`]) and the moment every job and
//! refinement has finished. It then moves the object by a twentieth of the
//! frame and times the re-analysis the same way. Throughout, it keeps the
//! longest UI pass (what blocks a frame) and the longest gap between frames
//! (rendering included), and it prints the stage timings of every job.

use std::time::{Duration, Instant};

use super::app::EditorApp;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    Opening,
    /// Waiting for everything to settle before moving the object.
    Settling(usize),
    /// Moved at this instant; waiting for the re-analysis.
    Moved(Instant),
    Done,
}

/// The bench's state machine, driven from the app's frame.
pub struct BenchOpen {
    launched: Instant,
    /// When the models were loaded (before the window opens), if known.
    models_loaded: Option<Instant>,
    phase: Phase,
    first_frame: Option<Duration>,
    background_shown: Option<Duration>,
    first_edit: Option<Duration>,
    /// Frames drawn up to the first edit (each costs the cores under a software rasteriser).
    frames_to_first_edit: usize,
    settled: Option<Duration>,
    reanalysis: Option<Duration>,
    longest_ui: (Duration, &'static str),
    /// The longest UI pass's parts ([`crate::gui::app::Stats::frame_parts`]).
    longest_parts: Vec<(&'static str, Duration)>,
    longest_interval: Duration,
    /// eframe's CPU time of every frame (UI, tessellation, paint
    /// submission), in order: the longest, and which frame it was.
    frame_cpus: Vec<f32>,
    last_frame: Option<Instant>,
    frames: usize,
}

impl BenchOpen {
    /// A bench timing from `launched` (the process start).
    #[must_use]
    pub fn new(launched: Instant) -> Self {
        Self {
            launched,
            models_loaded: None,
            phase: Phase::Opening,
            first_frame: None,
            background_shown: None,
            first_edit: None,
            frames_to_first_edit: 0,
            settled: None,
            reanalysis: None,
            longest_ui: (Duration::ZERO, ""),
            longest_parts: Vec::new(),
            longest_interval: Duration::ZERO,
            frame_cpus: Vec::new(),
            last_frame: None,
            frames: 0,
        }
    }

    /// Records when the models finished loading (the stages the editor
    /// starts with), if known.
    #[must_use]
    pub fn with_models_loaded(mut self, at: Option<Instant>) -> Self {
        self.models_loaded = at;
        self
    }

    /// Whether the whole script ran.
    #[must_use]
    pub fn done(&self) -> bool {
        self.phase == Phase::Done
    }

    /// Gives up after this long (a broken setup must not hang scripts).
    #[must_use]
    pub fn timed_out(&self) -> bool {
        self.launched.elapsed() > Duration::from_secs(600)
    }

    /// Called after each frame with the UI pass's duration and eframe's CPU
    /// time of the previous frame (`None` headless). Returns whether the
    /// bench needs another frame of its own: while it waits for the editor
    /// to settle and when it has just moved the object (the opening and the
    /// re-analysis run on the editor's own frames, as for a user).
    pub fn after_frame(
        &mut self,
        app: &mut EditorApp,
        ui_time: Duration,
        frame_cpu: Option<f32>,
    ) -> bool {
        let now = Instant::now();
        let since = now - self.launched;
        self.frames += 1;
        let during = match self.phase {
            Phase::Opening | Phase::Settling(_) => "opening",
            Phase::Moved(_) | Phase::Done => "re-analysis",
        };
        if ui_time > self.longest_ui.0 {
            self.longest_ui = (ui_time, during);
            self.longest_parts.clone_from(&app.stats.frame_parts);
        }
        self.frame_cpus.extend(frame_cpu);
        if let Some(prev) = self.last_frame {
            self.longest_interval = self.longest_interval.max(now - prev);
        }
        self.last_frame = Some(now);
        self.first_frame.get_or_insert(since);
        if app.display_size().is_some() {
            self.background_shown.get_or_insert(since);
        }
        let settling = matches!(self.phase, Phase::Settling(_));
        match self.phase {
            Phase::Opening => {
                if app.is_editable() && self.first_edit.is_none() {
                    self.first_edit = Some(since);
                    self.frames_to_first_edit = self.frames;
                }
                if app.is_ready() {
                    self.settled = Some(since);
                    self.phase = Phase::Settling(0);
                }
            }
            Phase::Settling(n) if n < 3 => {
                self.phase = if app.is_ready() {
                    Phase::Settling(n + 1)
                } else {
                    Phase::Settling(0)
                };
            }
            Phase::Settling(_) => {
                if let Some([w, _]) = app.full_size() {
                    app.edit.placement.center[0] -= w as f32 / 20.0;
                }
                self.phase = Phase::Moved(now);
            }
            Phase::Moved(at) => {
                if app.is_editable() {
                    self.reanalysis = Some(now - at);
                    self.phase = Phase::Done;
                }
            }
            Phase::Done => {}
        }
        settling
    }

    /// The figures (Markdown), with the stage timings of `app`'s jobs.
    #[must_use]
    pub fn table(&self, app: &EditorApp) -> String {
        let ms = |d: Option<Duration>| {
            d.map_or("n/a".to_owned(), |d| {
                format!("{:.0} ms", d.as_secs_f64() * 1e3)
            })
        };
        let mut s = String::new();
        if let (Some([w, h]), Some([dw, dh])) = (app.full_size(), app.display_size()) {
            s += &format!("background {w}x{h}, shown and analysed at {dw}x{dh}\n\n");
        }
        s += "| from launch to | time |\n|---|---|\n";
        if let Some(t) = self.models_loaded {
            s += &format!(
                "| models loaded (before the window opens) | {} |\n",
                ms(t.checked_duration_since(self.launched))
            );
        }
        s += &format!("| first frame | {} |\n", ms(self.first_frame));
        s += &format!("| background on screen | {} |\n", ms(self.background_shown));
        s += &format!(
            "| first edit (light draggable on the analysed scene) | {} ({} frames) |\n",
            ms(self.first_edit),
            self.frames_to_first_edit
        );
        s += &format!("| every job and refinement done | {} |\n", ms(self.settled));
        s += &format!(
            "| re-analysis after moving the object (from the move) | {} |\n",
            ms(self.reanalysis)
        );
        s += &format!(
            "\nlongest UI pass {:.1} ms ({}), longest frame CPU {:.1} ms, longest gap between frames {:.0} ms (the editor's own schedule: 250 ms at rest), {} frames\n",
            self.longest_ui.0.as_secs_f64() * 1e3,
            self.longest_ui.1,
            f64::from(self.frame_cpus.iter().copied().fold(0.0, f32::max)) * 1e3,
            self.longest_interval.as_secs_f64() * 1e3,
            self.frames
        );
        let parts: Vec<String> = self
            .longest_parts
            .iter()
            .map(|(n, d)| format!("{n} {:.1} ms", d.as_secs_f64() * 1e3))
            .collect();
        s += &format!("longest UI pass's parts: {}\n", parts.join(", "));
        let cpus: Vec<String> = self
            .frame_cpus
            .iter()
            .map(|c| format!("{:.0}", c * 1e3))
            .collect();
        s += &format!("frame CPU by frame, ms: {}\n", cpus.join(" "));
        for e in app.errors() {
            s += &format!("error shown: {e}\n");
        }
        s += "\n| job | total | stages |\n|---|---|---|\n";
        for (_, t) in app.job_log() {
            let stages: Vec<String> = t
                .stages
                .iter()
                .map(|(n, d)| format!("{n} {:.0}", d.as_secs_f64() * 1e3))
                .collect();
            s += &format!(
                "| {} | {:.0} ms | {} |\n",
                t.name,
                t.total.as_secs_f64() * 1e3,
                stages.join(", ")
            );
        }
        s
    }
}
