//! Autosave and crash recovery: the session (a [`Project`]: the inputs' paths
//! and the edit) is written atomically to the platform's data folder after
//! edits and on quit; a session that did not end cleanly is offered back on
//! the next start. A corrupt or stale autosave is reported in one line and
//! set aside (renamed beside itself), never a crash.
//!
//! One autosave file per user: two editors open at once share it and the
//! last to save wins (the record names its process, for the message).

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use super::project::Project;

/// The autosave format this build writes and reads.
pub const AUTOSAVE_VERSION: u32 = 1;

/// Least time between two autosaves while editing (the quit always saves).
pub const MIN_INTERVAL: Duration = Duration::from_millis(750);

/// What is on disk: the session and how it ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AutosaveRecord {
    /// [`AUTOSAVE_VERSION`].
    pub version: u32,
    /// Seconds since the Unix epoch when it was written.
    pub saved_at: u64,
    /// The process that wrote it.
    pub pid: u32,
    /// Whether the editor quit normally after writing it (then nothing is offered).
    pub clean_exit: bool,
    /// The session itself.
    pub project: Project,
}

impl AutosaveRecord {
    /// How long ago it was written, in words ("3 min ago").
    #[must_use]
    pub fn age_text(&self) -> String {
        let now = unix_now();
        let s = now.saturating_sub(self.saved_at);
        match s {
            0..=59 => format!("{s} s ago"),
            60..=3599 => format!("{} min ago", s / 60),
            3600..=86_399 => format!("{} h ago", s / 3600),
            _ => format!("{} days ago", s / 86_400),
        }
    }
}

/// What the next start finds.
#[derive(Debug)]
pub enum Recovery {
    /// No autosave, or one from a session that quit normally.
    Nothing,
    /// A session that did not end cleanly: offer it.
    Offer(Box<AutosaveRecord>),
    /// The autosave could not be used; it was moved to `aside` (if it could
    /// be). The message is one line for the status bar.
    SetAside { message: String },
}

/// The autosave file of one editor (`None` path: autosave off).
#[derive(Clone, Debug, Default)]
pub struct Autosave {
    path: Option<PathBuf>,
}

impl Autosave {
    /// Autosave to `path` (`None`: off).
    #[must_use]
    pub fn new(path: Option<PathBuf>) -> Self {
        Self { path }
    }

    /// The default location: `relight/autosave.json` in the platform's data
    /// folder (`$XDG_DATA_HOME` or `~/.local/share` on Linux, Application
    /// Support on macOS, `%APPDATA%` on Windows).
    #[must_use]
    pub fn default_path() -> Option<PathBuf> {
        dirs::data_dir().map(|d| d.join("relight").join("autosave.json"))
    }

    /// Where it writes.
    #[must_use]
    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    /// Writes the session atomically (temporary file, then rename).
    pub fn save(&self, project: &Project, clean_exit: bool) -> Result<()> {
        let Some(path) = &self.path else {
            return Ok(());
        };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
        let record = AutosaveRecord {
            version: AUTOSAVE_VERSION,
            saved_at: unix_now(),
            pid: std::process::id(),
            clean_exit,
            project: project.clone(),
        };
        crate::export::save_json(&record, path)
            .with_context(|| format!("cannot write the autosave {}", path.display()))?;
        Ok(())
    }

    /// Reads what the last session left. A corrupt file, one of another
    /// version, or one whose inputs are gone is moved aside and reported.
    #[must_use]
    pub fn check(&self) -> Recovery {
        let Some(path) = &self.path else {
            return Recovery::Nothing;
        };
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Recovery::Nothing,
            Err(e) => {
                return Recovery::SetAside {
                    message: format!("autosave {} unreadable ({e}); ignored", path.display()),
                }
            }
        };
        match parse(&text) {
            Ok(r) if r.clean_exit => Recovery::Nothing,
            Ok(r) => match missing_input(&r.project) {
                None => Recovery::Offer(Box::new(r)),
                Some(m) => self.set_aside(&format!(
                    "autosave points at a missing file {}",
                    m.display()
                )),
            },
            Err(e) => self.set_aside(&format!("autosave is corrupt ({e:#})")),
        }
    }

    /// Removes the autosave (the user declined it, or it was restored and
    /// will be rewritten on the next edit).
    pub fn discard(&self) {
        if let Some(p) = &self.path {
            let _ = std::fs::remove_file(p);
        }
    }

    fn set_aside(&self, why: &str) -> Recovery {
        let Some(path) = &self.path else {
            return Recovery::Nothing;
        };
        let aside = path.with_extension(format!("json.bad-{}", unix_now()));
        let message = match std::fs::rename(path, &aside) {
            Ok(()) => format!("{why}; set aside as {}", aside.display()),
            Err(e) => {
                // Could not move it: remove it, so it is not reported again.
                let _ = std::fs::remove_file(path);
                format!("{why}; removed (could not set it aside: {e})")
            }
        };
        Recovery::SetAside { message }
    }
}

fn unix_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// Parses an autosave record, checking its version and its project.
fn parse(text: &str) -> Result<AutosaveRecord> {
    #[derive(Deserialize)]
    struct Versioned {
        version: Option<u32>,
    }
    let v: Versioned = serde_json::from_str(text).context("not a JSON object")?;
    if v.version != Some(AUTOSAVE_VERSION) {
        bail!(
            "version {:?} (this build reads {AUTOSAVE_VERSION})",
            v.version
        );
    }
    let r: AutosaveRecord = serde_json::from_str(text)?;
    // The project's own checks (version, finite and in-range values).
    let p = Project::parse(&serde_json::to_string(&r.project)?)?;
    Ok(AutosaveRecord { project: p, ..r })
}

/// The first input file the project names that no longer exists.
fn missing_input(p: &Project) -> Option<&Path> {
    [&p.background, &p.object, &p.mask]
        .into_iter()
        .flatten()
        .map(PathBuf::as_path)
        .find(|f| !f.is_file())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gui::edit::Edit;
    use crate::gui::project::PROJECT_VERSION;
    use crate::light::LightOrigin;

    fn project(background: Option<PathBuf>) -> Project {
        let mut edit = Edit::default();
        edit.placement.center = [12.0, 34.0];
        edit.light.strength = 1.7;
        Project {
            version: PROJECT_VERSION,
            background,
            object: None,
            mask: None,
            edit,
            light_origin: LightOrigin::Set,
        }
    }

    #[test]
    fn an_unclean_session_is_offered_and_a_clean_one_is_not() {
        let dir = tempfile::tempdir().unwrap();
        let a = Autosave::new(Some(dir.path().join("sub").join("autosave.json")));
        assert!(matches!(a.check(), Recovery::Nothing));
        a.save(&project(None), false).unwrap();
        match a.check() {
            Recovery::Offer(r) => {
                assert_eq!(r.project, project(None));
                assert!(r.age_text().ends_with("ago"));
            }
            other => panic!("{other:?}"),
        }
        a.save(&project(None), true).unwrap();
        assert!(matches!(a.check(), Recovery::Nothing));
        a.discard();
        assert!(!a.path().unwrap().exists());
        // Off: nothing written, nothing found.
        let off = Autosave::new(None);
        off.save(&project(None), false).unwrap();
        assert!(matches!(off.check(), Recovery::Nothing));
    }

    #[test]
    fn corrupt_and_stale_autosaves_are_set_aside_in_one_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("autosave.json");
        let a = Autosave::new(Some(path.clone()));
        for bad in [
            "",
            "{\"version\": 1}",
            "{\"version\": 9, \"x\": 1}",
            "\u{0}\u{1}garbage",
        ] {
            std::fs::write(&path, bad).unwrap();
            match a.check() {
                Recovery::SetAside { message } => {
                    assert!(!message.contains('\n'), "{message}");
                    assert!(message.contains("corrupt"), "{message}");
                }
                other => panic!("{bad:?}: {other:?}"),
            }
            assert!(!path.exists(), "set aside");
        }
        let aside = std::fs::read_dir(dir.path())
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .file_name()
                    .to_string_lossy()
                    .contains(".bad-")
            })
            .count();
        assert!(aside >= 1);
        // A session whose background was deleted is stale.
        let bg = dir.path().join("bg.png");
        std::fs::write(&bg, b"x").unwrap();
        a.save(&project(Some(bg.clone())), false).unwrap();
        assert!(matches!(a.check(), Recovery::Offer(_)));
        std::fs::remove_file(&bg).unwrap();
        match a.check() {
            Recovery::SetAside { message } => assert!(message.contains("missing"), "{message}"),
            other => panic!("{other:?}"),
        }
        // Out-of-range values in the project are corrupt too.
        a.save(&project(None), false).unwrap();
        let t = std::fs::read_to_string(&path)
            .unwrap()
            .replace("\"strength\": 1.7", "\"strength\": -1.7");
        std::fs::write(&path, t).unwrap();
        assert!(matches!(a.check(), Recovery::SetAside { .. }));
    }
}
