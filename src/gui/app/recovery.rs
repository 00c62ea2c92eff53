//! The session's autosave and the offer to restore one after a crash.

#[allow(clippy::wildcard_imports)]
use super::*;

impl EditorApp {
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
    pub(super) fn autosave_tick(&mut self, ctx: &egui::Context, gesture: bool) {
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

    pub(super) fn recovery_window(&mut self, ctx: &egui::Context) {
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
}
