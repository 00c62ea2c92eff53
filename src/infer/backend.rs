//! Choosing the inference backend, once per process.
//!
//! ONNX Runtime is used when its shared library can be found (~4x faster
//! on the shipped re-shader); otherwise the same models run on the
//! pure-Rust tract backend, which runs them directly with a plan per input
//! shape ([`super::tract`]; ~4x faster than through `ort-tract`, the tract
//! implementation of `ort`'s API, which relight no longer links). With tract
//! no `ort` API is ever called, so no ONNX Runtime library is looked up.
//! `ort` is built with `load-dynamic` and without `download-binaries`, so
//! nothing is ever fetched, and the library is only ever loaded through
//! [`ort::init_from`] with an explicit path: `ort`'s
//! implicit loading (which panics when the library is missing) is never used.
//!
//! Where ONNX Runtime is looked for, in this order ([`onnxruntime_candidates`]):
//! 1. `ORT_DYLIB_PATH` (a file);
//! 2. the `onnxruntime` key of the configuration file;
//! 3. next to the `relight` executable (`libonnxruntime.so*`,
//!    `libonnxruntime*.dylib`, `onnxruntime.dll`);
//! 4. the `capi/` folder of an installed `onnxruntime` Python wheel (which
//!    ships `libonnxruntime.so.1.x.y`) under these prefixes: `$VIRTUAL_ENV`,
//!    `$CONDA_PREFIX`, `~/.local`, every `~/.pyenv/versions/*`, `/usr/local`,
//!    `/usr`, `/opt/homebrew`; in each, `lib/python3*/site-packages`,
//!    `lib/python3*/dist-packages`, `lib64/python3*/site-packages`,
//!    `lib/python3/dist-packages` (Debian) and `Lib/site-packages` (Windows);
//! 5. the system library search path (`libonnxruntime.so`, then
//!    `libonnxruntime.so.1`; on macOS/Windows the platform's name).
//!
//! Bare names are resolved against `LD_LIBRARY_PATH` and the usual library
//! folders. The first candidate that exists (and, when its file name
//! carries a version, is ONNX Runtime >= 1.24, the `api-24` feature) is
//! loaded; if that fails, tract runs (`ort` can attempt only one load per
//! process).

use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::OnceLock;

use ort::environment::Environment;

use crate::error::{Error, Result};

/// Which backend the user asked for (`--backend`, config key `backend`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
pub enum BackendChoice {
    /// ONNX Runtime when found, tract otherwise.
    #[default]
    #[serde(rename = "auto")]
    Auto,
    /// ONNX Runtime only; an error when it cannot be loaded.
    #[serde(rename = "onnxruntime")]
    OnnxRuntime,
    /// tract only (pure Rust, always available).
    #[serde(rename = "tract")]
    Tract,
}

impl FromStr for BackendChoice {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "auto" => Ok(Self::Auto),
            "onnxruntime" | "ort" | "onnx-runtime" => Ok(Self::OnnxRuntime),
            "tract" => Ok(Self::Tract),
            other => Err(format!(
                "unknown backend '{other}' (expected auto, onnxruntime or tract)"
            )),
        }
    }
}

impl std::fmt::Display for BackendChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Auto => "auto",
            Self::OnnxRuntime => "onnxruntime",
            Self::Tract => "tract",
        })
    }
}

/// The backend that actually runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendKind {
    /// Microsoft ONNX Runtime, loaded from a shared library at run time.
    OnnxRuntime,
    /// tract, the pure-Rust ONNX engine compiled into relight.
    Tract,
}

/// What runs the models: backend, version, where it was loaded from, and
/// the execution provider sessions ask for.
#[derive(Clone, Debug)]
pub struct BackendInfo {
    /// The backend.
    pub kind: BackendKind,
    /// Its version (`1.32.0` for ONNX Runtime, `0.23` for tract).
    pub version: String,
    /// The ONNX Runtime library file, `None` for tract.
    pub library: Option<PathBuf>,
    /// The execution provider requested for new sessions (`CPU` unless a
    /// cargo feature such as `cuda` added one; see [`super::ep`]).
    pub execution_provider: String,
    /// Why earlier candidates were not used (for `relight models` and `--verbose`).
    pub notes: Vec<String>,
}

impl BackendInfo {
    /// One line such as `ONNX Runtime 1.32.0 (CPU) from /path/libonnxruntime.so.1.32.0`.
    #[must_use]
    pub fn label(&self) -> String {
        match self.kind {
            BackendKind::OnnxRuntime => format!(
                "ONNX Runtime {} ({}){}",
                self.version,
                self.execution_provider,
                self.library
                    .as_ref()
                    .map_or(String::new(), |p| format!(" from {}", p.display()))
            ),
            BackendKind::Tract => format!("tract {} (pure Rust, CPU)", self.version),
        }
    }
}

struct Active {
    info: BackendInfo,
    /// ONNX Runtime's environment; `None` for tract, which needs none.
    env: Option<Environment>,
}

static ACTIVE: OnceLock<std::result::Result<Active, String>> = OnceLock::new();

/// Starts the backend (first call only; later calls return the same backend
/// whatever they ask, because `ort` binds one backend per process).
/// `library` is the configuration's explicit ONNX Runtime path.
pub fn init(choice: BackendChoice, library: Option<&Path>) -> Result<&'static BackendInfo> {
    let active = ACTIVE.get_or_init(|| start(choice, library));
    match active {
        Ok(a) => Ok(&a.info),
        Err(e) => Err(Error::Backend(e.clone())),
    }
}

/// The running backend, `None` before [`init`] (or after it failed).
#[must_use]
pub fn active() -> Option<&'static BackendInfo> {
    ACTIVE.get().and_then(|a| a.as_ref().ok()).map(|a| &a.info)
}

/// The running backend's kind and, for ONNX Runtime, its `ort`
/// environment, starting the default (`auto`) backend if none runs yet.
pub(crate) fn started() -> Result<(BackendKind, Option<&'static Environment>)> {
    let active = ACTIVE.get_or_init(|| start(BackendChoice::Auto, None));
    match active {
        Ok(a) => Ok((a.info.kind, a.env.as_ref())),
        Err(e) => Err(Error::Backend(e.clone())),
    }
}

/// A label for status bars and logs: the backend's [`BackendInfo::label`],
/// or `not started` / the start error.
#[must_use]
pub fn backend_label() -> String {
    match ACTIVE.get() {
        Some(Ok(a)) => a.info.label(),
        Some(Err(e)) => format!("no inference backend ({e})"),
        None => "inference backend not started".into(),
    }
}

fn start(choice: BackendChoice, library: Option<&Path>) -> std::result::Result<Active, String> {
    let mut notes = Vec::new();
    if choice != BackendChoice::Tract {
        // `ort::init_from` may be called at most once per process: after a
        // failed load, ort 2.0.0-rc.14 marks its library slot initialised
        // with no library in it, and a second call would use that. So the
        // candidates are screened here (existing file, version >= 1.24 when
        // the name carries one) and only the first survivor is loaded.
        let candidate = onnxruntime_candidates(library)
            .into_iter()
            .filter_map(|p| resolve(&p))
            .find(|p| match version_from_name(p) {
                Some((1, minor)) if minor < MIN_MINOR => {
                    notes.push(format!(
                        "{} is older than ONNX Runtime 1.{MIN_MINOR}",
                        p.display()
                    ));
                    false
                }
                _ => true,
            });
        if let Some(path) = candidate {
            match ort::init_from(&path) {
                Ok(builder) => {
                    // The library is now bound to `ort`: no fallback to tract after this point.
                    let env = builder
                        .with_name("relight")
                        .with_telemetry(false)
                        .build()
                        .map_err(|e| {
                            format!(
                                "ONNX Runtime loaded but did not start ({e}): {}",
                                path.display()
                            )
                        })?;
                    let version = onnxruntime_version(&path);
                    return Ok(Active {
                        info: BackendInfo {
                            kind: BackendKind::OnnxRuntime,
                            version,
                            library: Some(path),
                            execution_provider: super::ep::requested_label(),
                            notes,
                        },
                        env: Some(env),
                    });
                }
                Err(e) => notes.push(format!("{e}")),
            }
        }
        if choice == BackendChoice::OnnxRuntime {
            let tried = if notes.is_empty() {
                format!(
                    "no library found (tried {})",
                    onnxruntime_candidates(library)
                        .first()
                        .map_or("nothing".into(), |p| p.display().to_string())
                )
            } else {
                notes.join("; ")
            };
            return Err(format!(
                "ONNX Runtime requested (--backend onnxruntime) but not loadable: {tried} \
                 (set ORT_DYLIB_PATH or pip install onnxruntime)"
            ));
        }
        notes.push("ONNX Runtime not found: using tract".into());
    }
    Ok(Active {
        info: BackendInfo {
            kind: BackendKind::Tract,
            version: TRACT_VERSION.into(),
            library: None,
            execution_provider: "CPU".into(),
            notes,
        },
        env: None,
    })
}

/// The tract release relight is built with (the `tract-onnx` requirement in
/// Cargo.toml; a test keeps the two in step).
pub const TRACT_VERSION: &str = "0.23";

/// ONNX Runtime's version: from its build-info string (`git-branch=rel-1.32.0`)
/// or else from the library's file name (`libonnxruntime.so.1.32.0`).
fn onnxruntime_version(path: &Path) -> String {
    let info = ort::info();
    if let Some(rest) = info.split("git-branch=rel-").nth(1) {
        let v: String = rest
            .chars()
            .take_while(|c| c.is_ascii_digit() || *c == '.')
            .collect();
        if !v.is_empty() {
            return v;
        }
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let digits: Vec<&str> = name
        .split('.')
        .filter(|p| !p.is_empty() && p.chars().all(|c| c.is_ascii_digit()))
        .collect();
    if digits.is_empty() {
        "unknown".into()
    } else {
        digits.join(".")
    }
}

/// The oldest ONNX Runtime minor version the `api-24` build accepts (1.24).
const MIN_MINOR: u32 = 24;

/// `(major, minor)` from a versioned library name (`libonnxruntime.so.1.32.0`,
/// `libonnxruntime.1.32.0.dylib`), `None` when the name has none.
fn version_from_name(path: &Path) -> Option<(u32, u32)> {
    let name = path.file_name()?.to_string_lossy().into_owned();
    let nums: Vec<u32> = name.split('.').filter_map(|p| p.parse().ok()).collect();
    match nums.as_slice() {
        [major, minor, ..] => Some((*major, *minor)),
        _ => None,
    }
}

/// Folders the system loader searches, for resolving bare library names:
/// `LD_LIBRARY_PATH` / `DYLD_LIBRARY_PATH` / `PATH` (Windows), then the usual ones.
fn system_library_dirs() -> Vec<PathBuf> {
    let mut v = Vec::new();
    for var in ["LD_LIBRARY_PATH", "DYLD_LIBRARY_PATH"] {
        if let Some(p) = std::env::var_os(var) {
            v.extend(std::env::split_paths(&p));
        }
    }
    if cfg!(windows) {
        if let Some(p) = std::env::var_os("PATH") {
            v.extend(std::env::split_paths(&p));
        }
    }
    for d in [
        "/usr/local/lib",
        "/usr/local/lib64",
        "/usr/lib",
        "/usr/lib64",
        "/usr/lib/x86_64-linux-gnu",
        "/usr/lib/aarch64-linux-gnu",
        "/lib",
        "/opt/homebrew/lib",
    ] {
        v.push(PathBuf::from(d));
    }
    v
}

/// An existing library file for `candidate`: itself when it is a path, or
/// the first match in [`system_library_dirs`] for a bare name.
fn resolve(candidate: &Path) -> Option<PathBuf> {
    if candidate.components().count() > 1 || candidate.is_absolute() {
        return candidate.is_file().then(|| candidate.to_owned());
    }
    system_library_dirs()
        .into_iter()
        .map(|d| d.join(candidate))
        .find(|p| p.is_file())
}

/// The platform's file name of the ONNX Runtime library.
fn library_name() -> String {
    format!(
        "{}onnxruntime{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    )
}

/// Whether `name` is the ONNX Runtime library itself (not a provider plug-in).
fn is_onnxruntime_library(name: &str) -> bool {
    let lower = name.to_ascii_lowercase();
    (lower.starts_with("libonnxruntime.so")
        || (lower.starts_with("libonnxruntime") && lower.ends_with(".dylib"))
        || lower == "onnxruntime.dll")
        && !lower.contains("providers")
}

/// ONNX Runtime libraries in `dir`, newest version first.
fn libraries_in(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut found: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| is_onnxruntime_library(&n.to_string_lossy()))
        })
        .collect();
    // Longer names carry the full version (libonnxruntime.so.1.32.0): prefer them, newest first.
    found.sort_by(|a, b| b.cmp(a));
    found
}

/// Subfolders of `dir` whose names start with `prefix`.
fn subdirs(dir: &Path, prefix: &str) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(prefix))
        })
        .collect();
    v.sort_by(|a, b| b.cmp(a));
    v
}

/// The Python prefixes searched for an `onnxruntime` wheel, in order.
fn python_prefixes() -> Vec<PathBuf> {
    let mut v = Vec::new();
    for var in ["VIRTUAL_ENV", "CONDA_PREFIX"] {
        if let Some(p) = std::env::var_os(var).filter(|p| !p.is_empty()) {
            v.push(PathBuf::from(p));
        }
    }
    if let Some(home) = dirs::home_dir() {
        v.push(home.join(".local"));
        v.extend(subdirs(&home.join(".pyenv").join("versions"), ""));
    }
    for p in ["/usr/local", "/usr", "/opt/homebrew"] {
        v.push(PathBuf::from(p));
    }
    v
}

/// `capi/` folders of installed `onnxruntime` wheels (see the module docs for the layout).
fn wheel_capi_dirs() -> Vec<PathBuf> {
    let mut dirs_found = Vec::new();
    for prefix in python_prefixes() {
        let mut site = Vec::new();
        for lib in ["lib", "lib64"] {
            for py in subdirs(&prefix.join(lib), "python3") {
                site.push(py.join("site-packages"));
                site.push(py.join("dist-packages"));
            }
        }
        site.push(prefix.join("Lib").join("site-packages"));
        for s in site {
            let capi = s.join("onnxruntime").join("capi");
            if capi.is_dir() && !dirs_found.contains(&capi) {
                dirs_found.push(capi);
            }
        }
    }
    dirs_found
}

/// Every ONNX Runtime library path to try, in order (module docs). Bare
/// names at the end are resolved by the system's library search.
#[must_use]
pub fn onnxruntime_candidates(configured: Option<&Path>) -> Vec<PathBuf> {
    let mut v = Vec::new();
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        v.push(PathBuf::from(p));
    }
    if let Some(p) = configured {
        v.push(p.to_owned());
    }
    if let Some(dir) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_owned))
    {
        v.extend(libraries_in(&dir));
    }
    for capi in wheel_capi_dirs() {
        v.extend(libraries_in(&capi));
    }
    v.push(PathBuf::from(library_name()));
    if cfg!(target_os = "linux") {
        v.push(PathBuf::from("libonnxruntime.so.1"));
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choice_parses() {
        assert_eq!("auto".parse::<BackendChoice>(), Ok(BackendChoice::Auto));
        assert_eq!(
            "ONNXRuntime".parse::<BackendChoice>(),
            Ok(BackendChoice::OnnxRuntime)
        );
        assert_eq!("tract".parse::<BackendChoice>(), Ok(BackendChoice::Tract));
        assert!("cuda".parse::<BackendChoice>().is_err());
    }

    #[test]
    fn tract_version_matches_the_manifest() {
        let manifest = include_str!("../../Cargo.toml");
        let line = manifest
            .lines()
            .find(|l| l.starts_with("tract-onnx"))
            .unwrap_or_default();
        assert!(
            line.contains(&format!("version = \"{TRACT_VERSION}\"")),
            "Cargo.toml's tract-onnx line `{line}` does not ask for tract {TRACT_VERSION}"
        );
    }

    #[test]
    fn library_names() {
        assert!(is_onnxruntime_library("libonnxruntime.so.1.32.0"));
        assert!(is_onnxruntime_library("libonnxruntime.so"));
        assert!(is_onnxruntime_library("onnxruntime.dll"));
        assert!(!is_onnxruntime_library(
            "libonnxruntime_providers_shared.so"
        ));
        assert!(!is_onnxruntime_library("onnxruntime_pybind11_state.so"));
    }

    #[test]
    fn versions_from_names() {
        assert_eq!(
            version_from_name(Path::new("/x/libonnxruntime.so.1.32.0")),
            Some((1, 32))
        );
        assert_eq!(version_from_name(Path::new("libonnxruntime.so")), None);
        assert_eq!(resolve(Path::new("/nonexistent/libonnxruntime.so")), None);
    }

    #[test]
    fn candidates_end_with_the_system_name() {
        let c = onnxruntime_candidates(Some(Path::new("/nowhere/libonnxruntime.so")));
        assert!(c.contains(&PathBuf::from("/nowhere/libonnxruntime.so")));
        assert!(c.iter().any(|p| p == Path::new(&library_name())));
    }
}
