//! Project files (the editor's sessions, and what its autosave holds): the
//! inputs' paths and the edit (placement, light, albedo controls), versioned,
//! as JSON; never pixels. Also the recent-files list. In the library, not the
//! editor, so they parse (and are fuzzed) without the `gui` feature.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use crate::edit::Edit;
use crate::light::LightOrigin;

/// The project format this build writes and reads.
pub const PROJECT_VERSION: u32 = 1;

/// File-name extension of project files (`name.relight.json`).
pub const PROJECT_EXTENSION: &str = "relight.json";

/// A saved editing session.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Project {
    /// Format version, [`PROJECT_VERSION`].
    pub version: u32,
    /// Background photo; `None` is the built-in demo background.
    pub background: Option<PathBuf>,
    /// Object photo; `None` is the built-in demo object.
    pub object: Option<PathBuf>,
    /// Mask of the object photo; `None` uses the photo's alpha.
    pub mask: Option<PathBuf>,
    /// Placement, light, albedo controls and re-shading switch.
    pub edit: Edit,
    /// Whether `edit`'s light was still the estimate (the re-shading network
    /// may correct its level) or set by the user. Projects written before
    /// this field read as `set`: their light is kept as saved.
    #[serde(default = "user_set")]
    pub light_origin: LightOrigin,
}

fn user_set() -> LightOrigin {
    LightOrigin::Set
}

impl Project {
    /// Writes the project atomically as pretty JSON.
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::export::save_json(self, path)?;
        Ok(())
    }

    /// Reads a project; a malformed file or another version is an error naming the file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read project: {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("malformed project: {}", path.display()))
    }

    /// Parses project JSON, checking the version first so an unknown version
    /// is reported as such rather than as a missing field.
    pub fn parse(text: &str) -> Result<Self> {
        #[derive(Deserialize)]
        struct Versioned {
            version: Option<u32>,
        }
        let v: Versioned = serde_json::from_str(text).context("not a JSON object")?;
        match v.version {
            Some(PROJECT_VERSION) => {}
            Some(other) => bail!(
                "project version {other} is not supported (this build reads version {PROJECT_VERSION})"
            ),
            None => bail!("no \"version\" field"),
        }
        let mut p: Project = serde_json::from_str(text)?;
        // Out-of-range shadow controls (a hand-edited file) are brought into range.
        p.edit.shadow = p.edit.shadow.clamped();
        let l = &p.edit.light;
        let finite = l
            .direction
            .iter()
            .chain(&l.color)
            .chain(&l.ambient_color)
            .chain(&p.edit.placement.center)
            .chain([&l.strength, &l.ambient, &p.edit.placement.scale])
            .all(|v| v.is_finite());
        if !finite || p.edit.placement.scale <= 0.0 || l.strength < 0.0 || l.ambient < 0.0 {
            bail!("placement or light values out of range");
        }
        Ok(p)
    }
}

/// What a recent-files entry opens.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum RecentKind {
    Background,
    Object,
    Project,
}

/// One recent file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecentEntry {
    pub kind: RecentKind,
    pub path: PathBuf,
    /// The object's mask, for [`RecentKind::Object`].
    pub mask: Option<PathBuf>,
}

/// Most recent files kept.
pub const MAX_RECENT: usize = 10;

/// The recent-files list, stored as JSON at `path` (none: kept in memory only).
#[derive(Clone, Debug, Default)]
pub struct RecentFiles {
    pub entries: Vec<RecentEntry>,
    path: Option<PathBuf>,
}

impl RecentFiles {
    /// Loads the list from `path`; a missing or unreadable file gives an empty list.
    #[must_use]
    pub fn load(path: Option<PathBuf>) -> Self {
        let entries = path
            .as_deref()
            .and_then(|p| std::fs::read_to_string(p).ok())
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default();
        Self { entries, path }
    }

    /// The default location, in the user's configuration folder.
    #[must_use]
    pub fn default_path() -> Option<PathBuf> {
        dirs::config_dir().map(|d| d.join("relight").join("recent.json"))
    }

    /// Puts `entry` first (removing an older copy) and saves the list.
    pub fn push(&mut self, entry: RecentEntry) {
        self.entries
            .retain(|e| e.path != entry.path || e.kind != entry.kind);
        self.entries.insert(0, entry);
        self.entries.truncate(MAX_RECENT);
        if let Some(p) = &self.path {
            // Best effort: a read-only config folder must not disturb editing.
            if let Some(dir) = p.parent() {
                let _ = std::fs::create_dir_all(dir);
            }
            let _ = crate::export::save_json(&self.entries, p);
        }
    }
}

/// An absolute form of `p` for saving in a project (unchanged when it cannot be resolved).
#[must_use]
pub fn absolute(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Project {
        Project {
            version: PROJECT_VERSION,
            background: Some("/a/bg.jpeg".into()),
            object: None,
            mask: None,
            edit: Edit::default(),
            light_origin: LightOrigin::Estimated,
        }
    }

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.relight.json");
        let mut pr = sample();
        pr.edit.light.strength = 2.5;
        pr.edit.placement.center = [10.0, 20.0];
        pr.save(&p).unwrap();
        assert_eq!(Project::load(&p).unwrap(), pr);
        // A project without the field (written before it existed) keeps its light as the user's.
        let mut old: serde_json::Value = serde_json::to_value(&pr).unwrap();
        old.as_object_mut().unwrap().remove("light_origin");
        let old = Project::parse(&old.to_string()).unwrap();
        assert_eq!(old.light_origin, LightOrigin::Set);
        // Projects from before shadows read the default shadow; out-of-range controls are clamped.
        let mut v: serde_json::Value = serde_json::to_value(&pr).unwrap();
        v["edit"].as_object_mut().unwrap().remove("shadow");
        assert_eq!(
            Project::parse(&v.to_string()).unwrap().edit.shadow,
            crate::shadow::ShadowSettings::default()
        );
        v["edit"]["shadow"] =
            serde_json::json!({"enabled": false, "opacity": 7.0, "softness": -2.0});
        let s = Project::parse(&v.to_string()).unwrap().edit.shadow;
        assert_eq!((s.enabled, s.opacity, s.softness), (false, 1.0, 0.0));
        v["edit"]["shadow"] = serde_json::json!({"enabled": true, "darkness": 1.0});
        assert!(Project::parse(&v.to_string()).is_err());
    }

    #[test]
    fn malformed_projects_are_errors() {
        let good = serde_json::to_string(&sample()).unwrap();
        for bad in [
            String::new(),
            "[1,2]".into(),
            "{\"version\": 1}".into(),
            good.replace("\"version\":1", "\"version\":7"),
            good.replace("\"strength\":", "\"strength\":-"),
            good.replace("\"reshading\":true", "\"reshading\":true,\"extra\":1"),
        ] {
            assert!(Project::parse(&bad).is_err(), "{bad}");
        }
        let e = format!(
            "{:#}",
            Project::parse(&good.replace("\"version\":1", "\"version\":7")).unwrap_err()
        );
        assert!(e.contains("version 7"), "{e}");
    }

    #[test]
    fn recent_list_dedups_and_persists() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r").join("recent.json");
        let mut r = RecentFiles::load(Some(p.clone()));
        for name in ["a", "b", "a"] {
            r.push(RecentEntry {
                kind: RecentKind::Background,
                path: name.into(),
                mask: None,
            });
        }
        assert_eq!(r.entries.len(), 2);
        assert_eq!(r.entries[0].path, PathBuf::from("a"));
        assert_eq!(RecentFiles::load(Some(p)).entries, r.entries);
    }
}
