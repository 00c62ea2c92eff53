//! The library's error type. Every variant that concerns a file names it, last,
//! so a front end can print the error as one line (DESIGN §7).

use std::path::PathBuf;

/// Everything that can go wrong in the pipeline.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The file could not be opened or read.
    #[error("cannot read file ({io}): {}", path.display())]
    Read { path: PathBuf, io: std::io::Error },
    /// The bytes are not a valid image of a supported format (corrupt, truncated, unknown).
    #[error("cannot decode image ({reason}): {}", path.display())]
    Decode { path: PathBuf, reason: String },
    /// The image (or its header) exceeds the decoder limits that guard against decompression bombs.
    #[error("image too large ({reason}): {}", path.display())]
    TooLarge { path: PathBuf, reason: String },
    /// The image has no pixels.
    #[error("image is empty ({width}x{height} pixels): {}", path.display())]
    Empty {
        path: PathBuf,
        width: u32,
        height: u32,
    },
    /// Float pixels that are NaN, infinite or negative.
    #[error("invalid pixel values ({reason}): {}", path.display())]
    BadPixels { path: PathBuf, reason: String },
    /// The mask selects no pixel.
    #[error("mask is empty (no pixel selects the object): {}", path.display())]
    EmptyMask { path: PathBuf },
    /// The mask selects every pixel, leaving no background.
    #[error("mask covers the whole image (no background left): {}", path.display())]
    FullMask { path: PathBuf },
    /// The mask and the image it belongs to differ in size.
    #[error("mask is {mask_w}x{mask_h} but the image is {image_w}x{image_h}: {}", path.display())]
    MaskSize {
        path: PathBuf,
        mask_w: usize,
        mask_h: usize,
        image_w: usize,
        image_h: usize,
    },
    /// An object image with no alpha channel was given without a mask.
    #[error("object has no alpha channel and no mask was given (pass --mask): {}", path.display())]
    NoMask { path: PathBuf },
    /// The output could not be written; nothing was left at the destination.
    #[error("cannot write output ({reason}): {}", path.display())]
    Write { path: PathBuf, reason: String },
    /// The output path is one of the inputs.
    #[error("refusing to overwrite an input file: {}", path.display())]
    OverwriteInput { path: PathBuf },
    /// A batch folder lacks one of its files.
    #[error("missing {what} (expected {what}.png, .jpg, .jpeg, .tif, .webp or .exr): {}", path.display())]
    MissingInput { path: PathBuf, what: &'static str },
    /// A parameter is out of its domain (not a file problem).
    #[error("invalid parameter: {0}")]
    Invalid(String),
    /// The re-shading stage failed.
    #[error("re-shading failed: {0}")]
    Reshade(String),
    /// A model file is missing, unreadable, corrupt, breaks its slot's
    /// contract (the reason says what the contract expects), or produced
    /// NaN/infinite values. `path` is the model file (or `built-in ...`).
    #[error("model {reason}: {}", path.display())]
    Model { path: PathBuf, reason: String },
    /// No inference backend could be started (neither ONNX Runtime nor tract).
    #[error("inference backend unavailable: {0}")]
    Backend(String),
    /// A configuration file could not be read or parsed.
    #[error("invalid configuration ({reason}): {}", path.display())]
    Config { path: PathBuf, reason: String },
}

/// `Result` with the library's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
