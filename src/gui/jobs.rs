//! The editor's background jobs, one slot per kind: starting a job of a
//! kind cancels the one it replaces, the frame polls every slot at once and
//! the status bar lists what runs. What a load is for travels with its job
//! ([`LoadIntent`]), not in flags on the app.

use std::path::PathBuf;

use super::session::{ObjectSource, Placed, SceneData};
use super::worker::{Job, JobTiming};

/// The kinds of background job, one running at a time each.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JobKind {
    /// Decoding and analysing a background.
    Scene,
    /// Decoding an object and its mask.
    Object,
    /// Analysing the object at a placement (at the working size first).
    Place,
    /// Analysing it again at the display resolution once it rests.
    Refine,
    /// Writing an export.
    Export,
}

impl JobKind {
    /// Every kind, in status-bar order.
    pub const ALL: [JobKind; 5] = [
        JobKind::Scene,
        JobKind::Object,
        JobKind::Place,
        JobKind::Refine,
        JobKind::Export,
    ];

    fn index(self) -> usize {
        self as usize
    }
}

/// Why an input is loaded, carried with its job to where the result lands.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LoadIntent {
    /// Keep the current placement (a project's inputs, a new mask for the
    /// same object image) instead of the default one.
    pub keep_placement: bool,
    /// The input comes from a project: its light is the project's, not the
    /// new estimate.
    pub from_project: bool,
}

/// What a finished job hands back.
pub enum JobOutput {
    Scene {
        scene: SceneData,
        intent: LoadIntent,
    },
    Object {
        object: ObjectSource,
        intent: LoadIntent,
    },
    /// A placement's analysis and, for the CPU preview, its first pass
    /// computed in the same job (the UI thread only uploads it).
    Placed(Placed, Option<Box<super::app::FirstPreview>>),
    /// A display-resolution analysis of the placement a [`JobOutput::Placed`] showed.
    Refined(Placed),
    Exported(PathBuf),
}

/// The running jobs, by kind.
#[derive(Default)]
pub struct Jobs {
    slots: [Option<Job<JobOutput>>; 5],
    /// The stage timings of the last jobs that finished (newest last, at most [`LOG_LEN`]).
    pub log: Vec<(JobKind, JobTiming)>,
}

/// Finished jobs the log keeps.
pub const LOG_LEN: usize = 32;

impl Jobs {
    /// Runs `job` as the job of `kind`, cancelling the one it replaces.
    pub fn start(&mut self, kind: JobKind, job: Job<JobOutput>) {
        if let Some(old) = self.slots[kind.index()].replace(job) {
            old.cancel();
        }
    }

    /// Whether a job of `kind` runs.
    #[must_use]
    pub fn is_running(&self, kind: JobKind) -> bool {
        self.slots[kind.index()].is_some()
    }

    /// Whether any job runs.
    #[must_use]
    pub fn any(&self) -> bool {
        self.slots.iter().any(Option::is_some)
    }

    /// Cancels the job of `kind`, if one runs (its result is never delivered).
    pub fn cancel(&mut self, kind: JobKind) {
        if let Some(job) = self.slots[kind.index()].take() {
            job.cancel();
        }
    }

    /// Cancels every job (they stop at their next stage boundary).
    pub fn cancel_all(&mut self) {
        for job in self.slots.iter_mut().filter_map(Option::take) {
            job.cancel();
        }
    }

    /// The jobs that finished since the last call, with their results, in
    /// [`JobKind::ALL`] order; their slots are free again.
    pub fn poll(&mut self) -> Vec<(JobKind, anyhow::Result<JobOutput>)> {
        let mut done = Vec::new();
        for kind in JobKind::ALL {
            let slot = &mut self.slots[kind.index()];
            if let Some(r) = slot.as_ref().and_then(Job::poll) {
                if let Some(job) = slot.take() {
                    if self.log.len() >= LOG_LEN {
                        self.log.remove(0);
                    }
                    self.log.push((kind, job.timing()));
                }
                done.push((kind, r));
            }
        }
        done
    }

    /// The running jobs, in [`JobKind::ALL`] order.
    pub fn running(&self) -> impl Iterator<Item = &Job<JobOutput>> {
        self.slots.iter().flatten()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gui::worker::Repaint;
    use std::time::{Duration, Instant};

    fn wait(jobs: &mut Jobs) -> Vec<(JobKind, anyhow::Result<JobOutput>)> {
        let t0 = Instant::now();
        loop {
            let done = jobs.poll();
            if !done.is_empty() || t0.elapsed() > Duration::from_secs(10) {
                return done;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    #[test]
    fn a_new_job_of_a_kind_cancels_the_old_one_and_finished_jobs_free_their_slot() {
        let mut jobs = Jobs::default();
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let first = Job::spawn("first", &["wait", "after"], Repaint::default(), move |jc| {
            let _ = rx.recv();
            jc.stage(1)?;
            Ok(JobOutput::Exported(PathBuf::from("first")))
        });
        let cancelled = Job::spawn("probe", &["x"], Repaint::default(), |_| {
            Ok(JobOutput::Exported(PathBuf::from("probe")))
        });
        jobs.start(JobKind::Export, first);
        assert!(jobs.is_running(JobKind::Export) && !jobs.is_running(JobKind::Scene));
        jobs.start(JobKind::Place, cancelled);
        assert_eq!(jobs.running().count(), 2);
        let done = wait(&mut jobs);
        assert!(matches!(
            done.as_slice(),
            [(JobKind::Place, Ok(JobOutput::Exported(_)))]
        ));
        assert!(!jobs.is_running(JobKind::Place));
        // The replacement cancels the blocked export: it stops at its next stage.
        let second = Job::spawn("second", &["x"], Repaint::default(), |_| {
            Ok(JobOutput::Exported(PathBuf::from("second")))
        });
        jobs.start(JobKind::Export, second);
        let _ = tx.send(());
        let done = wait(&mut jobs);
        match done.as_slice() {
            [(JobKind::Export, Ok(JobOutput::Exported(p)))] => {
                assert_eq!(p, &PathBuf::from("second"))
            }
            _ => panic!("the replacement's result only"),
        }
        assert!(!jobs.any());
        jobs.cancel_all();
    }
}
