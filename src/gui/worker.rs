//! Work off the UI thread.
//!
//! [`Job`]: one long task (decoding and analysing an image, an export) on its
//! own thread, reporting which stage it is in and cancellable between stages;
//! the app keeps one job per kind, and starting a new one cancels the old
//! (latest wins; a cancelled job's result is never delivered).
//!
//! [`ReshadeWorker`]: one persistent thread that re-shades the newest edit.
//! Requests go into a one-slot mailbox, so a request that was not started yet
//! is replaced by a newer one; every request carries a generation number and
//! the app drops results whose generation is not the newest it sent.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{channel, Receiver, TryRecvError};
use std::sync::{Arc, Condvar, Mutex, OnceLock};
use std::time::{Duration, Instant};

use crate::buffer::{Plane, Rgb};
use crate::pipeline::{lambertian, reshade, AlbedoResult, ObjectAnalysis, Stages};

use super::edit::{AlbedoControls, LightEdit};

/// Asks the editor's window to repaint, from any thread. The window's
/// context is attached on its first frame, so jobs can start before the
/// window exists (decoding and analysis then overlap the window's creation);
/// a job that finishes earlier is picked up by the first frame's poll.
#[derive(Clone, Default)]
pub struct Repaint(Arc<OnceLock<eframe::egui::Context>>);

impl Repaint {
    /// Attaches the window's context (the first call wins).
    pub fn attach(&self, ctx: &eframe::egui::Context) {
        let _ = self.0.set(ctx.clone());
    }

    /// Asks for a repaint once a context is attached (no-op before).
    pub fn request(&self) {
        if let Some(c) = self.0.get() {
            c.request_repaint();
        }
    }
}

/// The error of a job the user cancelled.
#[derive(Debug, thiserror::Error)]
#[error("cancelled")]
pub struct Cancelled;

/// What a running job can see: where to report its stage, whether it was cancelled.
#[derive(Clone)]
pub struct JobContext {
    stage: Arc<AtomicUsize>,
    cancel: Arc<AtomicBool>,
    repaint: Repaint,
    /// When each stage was entered (for `--bench-open` and the job log).
    entered: Arc<Mutex<Vec<(usize, Instant)>>>,
}

impl JobContext {
    /// Enters stage `i` (an index into the job's stage names); errors when cancelled.
    pub fn stage(&self, i: usize) -> Result<(), Cancelled> {
        self.check()?;
        self.stage.store(i, Ordering::Relaxed);
        if let Ok(mut e) = self.entered.lock() {
            e.push((i, Instant::now()));
        }
        // No frame is asked for here: the status bar's progress moves with
        // the busy editor's periodic repaint, and under a software
        // rasteriser a frame per stage took the cores the stages needed.
        // The job's end asks for one (the result must land at once).
        Ok(())
    }

    /// Errors when the job was cancelled.
    pub fn check(&self) -> Result<(), Cancelled> {
        if self.cancel.load(Ordering::Relaxed) {
            Err(Cancelled)
        } else {
            Ok(())
        }
    }
}

/// A task running on its own thread.
pub struct Job<T> {
    /// What the job does, for the status bar ("Analysing background").
    pub name: String,
    /// Names of its stages, in order.
    pub stages: &'static [&'static str],
    stage: Arc<AtomicUsize>,
    cancel: Arc<AtomicBool>,
    rx: Receiver<anyhow::Result<T>>,
    started: Instant,
    entered: Arc<Mutex<Vec<(usize, Instant)>>>,
}

/// How long a finished job spent in each stage (the job log, `--bench-open`).
#[derive(Clone, Debug)]
pub struct JobTiming {
    pub name: String,
    /// From start to result.
    pub total: Duration,
    /// Each stage entered, in order, and the time until the next (or the end).
    pub stages: Vec<(&'static str, Duration)>,
}

impl<T: Send + 'static> Job<T> {
    /// Starts `f` on a new thread; `repaint` is asked for a frame when it is done.
    pub fn spawn(
        name: impl Into<String>,
        stages: &'static [&'static str],
        repaint: Repaint,
        f: impl FnOnce(&JobContext) -> anyhow::Result<T> + Send + 'static,
    ) -> Self {
        let (tx, rx) = channel();
        let stage = Arc::new(AtomicUsize::new(0));
        let cancel = Arc::new(AtomicBool::new(false));
        let entered = Arc::new(Mutex::new(Vec::new()));
        let jc = JobContext {
            stage: stage.clone(),
            cancel: cancel.clone(),
            repaint,
            entered: entered.clone(),
        };
        let name = name.into();
        let spawned = std::thread::Builder::new()
            .name(format!("relight: {name}"))
            .spawn(move || {
                // A panic inside a stage becomes an error message, never a crash of the editor.
                let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(&jc)))
                    .unwrap_or_else(|p| {
                        let msg = p
                            .downcast_ref::<String>()
                            .cloned()
                            .or_else(|| p.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                            .unwrap_or_else(|| "unknown panic".into());
                        Err(anyhow::anyhow!("internal error: {msg}"))
                    });
                let _ = tx.send(result);
                jc.repaint.request();
            });
        if let Err(e) = spawned {
            // No thread: report it as the job's result.
            let (tx, rx2) = channel();
            let _ = tx.send(Err(anyhow::anyhow!("cannot start a worker thread: {e}")));
            return Self {
                name,
                stages,
                stage,
                cancel,
                rx: rx2,
                started: Instant::now(),
                entered,
            };
        }
        Self {
            name,
            stages,
            stage,
            cancel,
            rx,
            started: Instant::now(),
            entered,
        }
    }

    /// The stages' durations so far (a finished job's: all of them).
    #[must_use]
    pub fn timing(&self) -> JobTiming {
        let now = Instant::now();
        let entered = self.entered.lock().map(|e| e.clone()).unwrap_or_default();
        let stages = entered
            .iter()
            .enumerate()
            .map(|(k, &(i, t))| {
                let end = entered.get(k + 1).map_or(now, |n| n.1);
                (self.stages.get(i).copied().unwrap_or("?"), end - t)
            })
            .collect();
        JobTiming {
            name: self.name.clone(),
            total: now - self.started,
            stages,
        }
    }

    /// The result once the job finished (`None` while it runs). A cancelled
    /// job reports `Err(Cancelled)`.
    pub fn poll(&self) -> Option<anyhow::Result<T>> {
        match self.rx.try_recv() {
            Ok(r) => Some(r),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => Some(Err(anyhow::anyhow!("worker stopped"))),
        }
    }

    /// Asks the job to stop at its next stage boundary.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// The current stage index and name.
    #[must_use]
    pub fn progress(&self) -> (usize, &'static str) {
        let i = self
            .stage
            .load(Ordering::Relaxed)
            .min(self.stages.len().saturating_sub(1));
        (i, self.stages.get(i).copied().unwrap_or(""))
    }

    /// Fraction done, counting finished stages.
    #[must_use]
    pub fn fraction(&self) -> f32 {
        let (i, _) = self.progress();
        i as f32 / self.stages.len().max(1) as f32
    }

    /// How long the job has run.
    #[must_use]
    pub fn elapsed(&self) -> Duration {
        self.started.elapsed()
    }
}

impl<T> Drop for Job<T> {
    fn drop(&mut self) {
        // A job nobody waits for any more stops at its next stage.
        self.cancel.store(true, Ordering::Relaxed);
    }
}

/// Whether an error is a cancellation (not shown to the user).
#[must_use]
pub fn is_cancelled(e: &anyhow::Error) -> bool {
    e.downcast_ref::<Cancelled>().is_some()
}

/// A request to the re-shading worker.
#[derive(Clone)]
pub struct ReshadeRequest {
    /// Increases with every request; results carry it back.
    pub generation: u64,
    /// Which object analysis this is for (changes when the object is re-analysed).
    pub object_id: u64,
    pub object: Arc<ObjectAnalysis>,
    pub light: LightEdit,
    /// Whether `light` is the estimate or the user's (the network's `light_set`).
    pub origin: crate::light::LightOrigin,
    pub albedo: AlbedoControls,
    /// Run the re-shader (off: the refined shading is the Lambertian one).
    pub reshading: bool,
}

/// What the worker computed for one request.
#[derive(Clone)]
pub struct ReshadeResult {
    pub generation: u64,
    pub object_id: u64,
    pub light: LightEdit,
    /// The origin the re-shader was told for `light`.
    pub origin: crate::light::LightOrigin,
    pub albedo_controls: AlbedoControls,
    pub albedo: Arc<AlbedoResult>,
    /// The refined shading for `light` (the Lambertian one when re-shading is off).
    pub refined: Arc<Plane>,
    /// Whether `refined` came from the re-shader.
    pub reshaded: bool,
    /// Whether the request asked for re-shading.
    pub reshading_requested: bool,
    /// Time inside the re-shader.
    pub reshade_time: Duration,
    /// Time for the whole request (albedo edit when it changed, Lambertian, re-shading).
    pub total_time: Duration,
    /// An error from the re-shader (the Lambertian shading is used instead)
    /// or from the albedo estimate (the hand adjustments apply on the identity).
    pub error: Option<String>,
}

struct Mailbox {
    request: Option<ReshadeRequest>,
    shutdown: bool,
}

/// The persistent re-shading thread.
pub struct ReshadeWorker {
    mailbox: Arc<(Mutex<Mailbox>, Condvar)>,
    rx: Receiver<ReshadeResult>,
    next_generation: u64,
    latest_sent: u64,
    /// Results dropped because a newer request had been sent.
    pub dropped: u64,
    /// Requests replaced in the mailbox before the worker started them.
    pub superseded: Arc<AtomicUsize>,
}

impl ReshadeWorker {
    /// Starts the thread; `repaint` is asked for a frame when a result is ready.
    #[must_use]
    pub fn new(stages: Stages, repaint: Repaint) -> Self {
        let mailbox = Arc::new((
            Mutex::new(Mailbox {
                request: None,
                shutdown: false,
            }),
            Condvar::new(),
        ));
        let (tx, rx) = channel();
        let mb = mailbox.clone();
        let superseded = Arc::new(AtomicUsize::new(0));
        let _ = std::thread::Builder::new()
            .name("relight: re-shading".into())
            .spawn(move || {
                // The albedo side (and its estimate's error) of the last object and controls.
                type Cached = (u64, AlbedoControls, Arc<AlbedoResult>, Option<String>);
                let mut cache: Option<Cached> = None;
                loop {
                    let req = {
                        let (lock, cv) = &*mb;
                        let Ok(mut g) = lock.lock() else { return };
                        loop {
                            if g.shutdown {
                                return;
                            }
                            if let Some(r) = g.request.take() {
                                break r;
                            }
                            g = match cv.wait(g) {
                                Ok(g) => g,
                                Err(_) => return,
                            };
                        }
                    };
                    let t0 = Instant::now();
                    let (albedo, albedo_error) = match &cache {
                        Some((id, c, a, e)) if *id == req.object_id && *c == req.albedo => {
                            (a.clone(), e.clone())
                        }
                        _ => {
                            let (a, e) = req.albedo.albedo(stages.albedo.as_ref(), &req.object);
                            let (a, e) = (Arc::new(a), e.map(|e| format!("albedo: {e}")));
                            cache = Some((req.object_id, req.albedo, a.clone(), e.clone()));
                            (a, e)
                        }
                    };
                    let lam = lambertian(&req.object, &req.light.light());
                    let t1 = Instant::now();
                    let (refined, reshaded, error) = if req.reshading {
                        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                            reshade(stages.reshader.as_ref(), &req.object, &lam, req.origin)
                        }));
                        match r {
                            Ok(Ok(p)) => (p, true, None),
                            Ok(Err(e)) => (lam, false, Some(e.to_string())),
                            Err(_) => (lam, false, Some("the re-shader panicked".into())),
                        }
                    } else {
                        (lam, false, None)
                    };
                    let reshade_time = t1.elapsed();
                    let res = ReshadeResult {
                        generation: req.generation,
                        object_id: req.object_id,
                        light: req.light,
                        origin: req.origin,
                        albedo_controls: req.albedo,
                        albedo,
                        refined: Arc::new(refined),
                        reshaded,
                        reshading_requested: req.reshading,
                        reshade_time,
                        total_time: t0.elapsed(),
                        error: error.or(albedo_error),
                    };
                    if tx.send(res).is_err() {
                        return;
                    }
                    repaint.request();
                }
            });
        Self {
            mailbox,
            rx,
            next_generation: 1,
            latest_sent: 0,
            dropped: 0,
            superseded,
        }
    }

    /// Sends a request built by `make(generation)`, replacing any request not started yet.
    pub fn request(&mut self, make: impl FnOnce(u64) -> ReshadeRequest) -> u64 {
        let generation = self.next_generation;
        self.next_generation += 1;
        self.latest_sent = generation;
        let req = make(generation);
        let (lock, cv) = &*self.mailbox;
        if let Ok(mut g) = lock.lock() {
            if g.request.replace(req).is_some() {
                self.superseded.fetch_add(1, Ordering::Relaxed);
            }
            cv.notify_one();
        }
        generation
    }

    /// The newest result for the newest request, if it arrived; stale results are dropped.
    pub fn poll(&mut self) -> Option<ReshadeResult> {
        let mut newest = None;
        while let Ok(r) = self.rx.try_recv() {
            if r.generation == self.latest_sent {
                newest = Some(r);
            } else {
                self.dropped += 1;
            }
        }
        newest
    }

    /// Whether the newest request has not been answered yet.
    #[must_use]
    pub fn pending(&self, last_received: u64) -> bool {
        last_received < self.latest_sent
    }

    /// The generation of the newest request sent.
    #[must_use]
    pub fn latest(&self) -> u64 {
        self.latest_sent
    }
}

impl Drop for ReshadeWorker {
    fn drop(&mut self) {
        let (lock, cv) = &*self.mailbox;
        if let Ok(mut g) = lock.lock() {
            g.shutdown = true;
            cv.notify_all();
        }
    }
}

/// Keeps `rgb` alive for a preview while a new albedo is computed (used by the app).
pub type SharedRgb = Arc<Rgb>;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reshade::{ReshadeInput, Reshader};

    /// A slow re-shader that brightens the shading, to see latest-wins.
    struct Slow;
    impl Reshader for Slow {
        fn name(&self) -> &str {
            "slow test"
        }
        fn reshade(&self, input: &ReshadeInput<'_>) -> crate::Result<Plane> {
            std::thread::sleep(Duration::from_millis(40));
            // Within the level guard's band, so it comes back unchanged.
            Ok(input.lambertian.map(|s| s * 1.1))
        }
    }

    #[test]
    fn latest_request_wins_and_stale_results_are_dropped() {
        let object = Arc::new(super::super::render::tests_support::small_object());
        let stages = Stages {
            reshader: Arc::new(Slow),
            ..Stages::default()
        };
        let mut w = ReshadeWorker::new(stages, Repaint::default());
        let mut last = 0;
        for i in 0..10 {
            let light = LightEdit {
                strength: 0.5 + i as f32 * 0.1,
                ..LightEdit::default()
            };
            last = w.request(|generation| ReshadeRequest {
                generation,
                object_id: 1,
                object: object.clone(),
                light,
                origin: crate::light::LightOrigin::Set,
                albedo: AlbedoControls::default(),
                reshading: true,
            });
        }
        let t0 = Instant::now();
        let got = loop {
            if let Some(r) = w.poll() {
                break r;
            }
            assert!(t0.elapsed() < Duration::from_secs(20), "no result");
            std::thread::sleep(Duration::from_millis(5));
        };
        assert_eq!(got.generation, last);
        assert!((got.light.strength - 1.4).abs() < 1e-6);
        assert!(got.reshaded);
        // Most of the ten requests never ran: they were replaced in the mailbox.
        assert!(w.superseded.load(Ordering::Relaxed) >= 5);
        // Refined is the re-shader's output (1.1x the Lambertian).
        let lam = lambertian(&object, &got.light.light());
        assert!((got.refined.data[0] - 1.1 * lam.data[0]).abs() < 1e-5);
    }

    #[test]
    fn jobs_report_stages_and_cancel() {
        let (go_tx, go_rx) = std::sync::mpsc::channel::<()>();
        let job = Job::spawn("test", &["one", "two"], Repaint::default(), move |jc| {
            jc.stage(1)?;
            let _ = go_rx.recv();
            jc.check()?;
            Ok(5)
        });
        let t0 = Instant::now();
        while job.progress().0 != 1 {
            assert!(t0.elapsed() < Duration::from_secs(10));
            std::thread::sleep(Duration::from_millis(1));
        }
        assert_eq!(job.progress().1, "two");
        job.cancel();
        let _ = go_tx.send(());
        let r = loop {
            if let Some(r) = job.poll() {
                break r;
            }
            std::thread::sleep(Duration::from_millis(1));
        };
        assert!(is_cancelled(&r.unwrap_err()));
        // A panicking job is an error, not a crash.
        let job: Job<()> = Job::spawn("panics", &["x"], Repaint::default(), |_| panic!("boom"));
        let r = loop {
            if let Some(r) = job.poll() {
                break r;
            }
            std::thread::sleep(Duration::from_millis(1));
        };
        assert!(format!("{}", r.unwrap_err()).contains("boom"));
    }
}
