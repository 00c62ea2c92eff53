//! Shared helpers for the bad-input tests (DESIGN §7): a small valid scene
//! written at test time, a runner for the real `relight` binary, the checks
//! every bad input must pass (exit 1, one line naming the file, nothing
//! written), and hand-made PNG chunks for headers the `image` crate won't write.
//!
//! Each `tests/bad_input/*.rs` module (and mask_formats) uses only some helpers, hence `dead_code` is
//! allowed for the whole module.

#![allow(dead_code, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use image::{GrayImage, ImageFormat, Luma, Rgb, RgbImage};

/// Width of the test scene, in pixels.
pub const W: u32 = 64;
/// Height of the test scene, in pixels.
pub const H: u32 = 48;

/// A small deterministic pseudo-random generator (xorshift32), so fixtures are
/// the same on every run without a `rand` dependency.
pub struct Xorshift(pub u32);

impl Xorshift {
    pub fn next_u32(&mut self) -> u32 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.0 = x;
        x
    }

    pub fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| (self.next_u32() >> 24) as u8).collect()
    }
}

/// A textured background: a warm vertical gradient lit from the upper left,
/// with a little deterministic noise so the light fit has something to fit.
#[must_use]
pub fn background(w: u32, h: u32) -> RgbImage {
    let mut rng = Xorshift(0x9e37_79b9);
    RgbImage::from_fn(w, h, |x, y| {
        let fx = x as f32 / w as f32;
        let fy = y as f32 / h as f32;
        let light = 0.35 + 0.45 * (1.0 - fx) * (1.0 - 0.5 * fy);
        let stripe = if (x / 8 + y / 8) % 2 == 0 { 1.0 } else { 0.85 };
        let noise = (rng.next_u32() % 13) as f32 - 6.0;
        let c = |base: f32| (base * light * stripe * 255.0 + noise).clamp(0.0, 255.0) as u8;
        Rgb([c(0.95), c(0.8), c(0.6)])
    })
}

/// The object mask: an ellipse in the middle of a `w x h` frame, 255 inside, 0 outside.
#[must_use]
pub fn blob_mask(w: u32, h: u32) -> GrayImage {
    GrayImage::from_fn(w, h, |x, y| {
        Luma([if in_blob(x, y, w, h) { 255 } else { 0 }])
    })
}

/// Whether `(x, y)` lies in the blob of [`blob_mask`].
#[must_use]
pub fn in_blob(x: u32, y: u32, w: u32, h: u32) -> bool {
    let dx = (x as f32 + 0.5 - w as f32 / 2.0) / (w as f32 / 4.0);
    let dy = (y as f32 + 0.5 - h as f32 / 2.0) / (h as f32 / 4.0);
    dx * dx + dy * dy <= 1.0
}

/// The naive composite: `bg` with a bluish shaded ball pasted inside the blob.
#[must_use]
pub fn composite(bg: &RgbImage) -> RgbImage {
    let (w, h) = bg.dimensions();
    let mut out = bg.clone();
    for (x, y, p) in out.enumerate_pixels_mut() {
        if in_blob(x, y, w, h) {
            let shade = 0.5 + 0.5 * (x as f32 / w as f32);
            *p = Rgb([
                (60.0 * shade) as u8,
                (110.0 * shade) as u8,
                (220.0 * shade) as u8,
            ]);
        }
    }
    out
}

/// An object photo for `compose`: a `w x h` RGB picture of the ball on grey, no alpha.
#[must_use]
pub fn object_rgb(w: u32, h: u32) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        if in_blob(x, y, w, h) {
            Rgb([200, 60, 40])
        } else {
            Rgb([128, 128, 128])
        }
    })
}

/// Paths of a valid harmonize scene written as PNGs into a folder.
pub struct Scene {
    pub bg: PathBuf,
    pub composite: PathBuf,
    pub mask: PathBuf,
}

/// Writes `bg.png`, `composite.png` and `mask.png` (64x48) into `dir`.
#[must_use]
pub fn write_scene(dir: &Path) -> Scene {
    let bg = background(W, H);
    let scene = Scene {
        bg: dir.join("bg.png"),
        composite: dir.join("composite.png"),
        mask: dir.join("mask.png"),
    };
    bg.save(&scene.bg).expect("write bg fixture");
    composite(&bg)
        .save(&scene.composite)
        .expect("write composite fixture");
    blob_mask(W, H)
        .save(&scene.mask)
        .expect("write mask fixture");
    scene
}

/// Encodes `img` as `format` in memory.
#[must_use]
pub fn encode(img: &image::DynamicImage, format: ImageFormat) -> Vec<u8> {
    let mut buf = std::io::Cursor::new(Vec::new());
    img.write_to(&mut buf, format).expect("encode fixture");
    buf.into_inner()
}

/// A fresh empty folder `out` inside `dir`, for the outputs of one run.
#[must_use]
pub fn out_dir(dir: &Path) -> PathBuf {
    let out = dir.join("out");
    std::fs::create_dir(&out).expect("create output folder");
    out
}

/// Runs the real `relight` binary with `args`.
pub fn relight<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    Command::new(env!("CARGO_BIN_EXE_relight"))
        .args(args)
        .output()
        .expect("run the relight binary")
}

/// Runs `relight harmonize --bg --composite --mask --out` with these paths.
pub fn harmonize(bg: &Path, composite: &Path, mask: &Path, out: &Path) -> Output {
    harmonize_with(bg, composite, mask, out, &[])
}

/// [`harmonize`] with `extra` flags after the paths.
pub fn harmonize_with(
    bg: &Path,
    composite: &Path,
    mask: &Path,
    out: &Path,
    extra: &[&str],
) -> Output {
    let mut args: Vec<&std::ffi::OsStr> = vec![
        "harmonize".as_ref(),
        "--bg".as_ref(),
        bg.as_os_str(),
        "--composite".as_ref(),
        composite.as_os_str(),
        "--mask".as_ref(),
        mask.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ];
    args.extend(extra.iter().map(std::ffi::OsStr::new));
    relight(args)
}

/// Stderr of `out`, as text.
#[must_use]
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The DESIGN §7 contract for a bad input: exit status exactly 1, no panic,
/// stderr exactly one line, naming `path` and containing one of `what`
/// (case-insensitive, outside the path). Returns that line.
pub fn assert_one_line_error(out: &Output, path: &Path, what: &[&str]) -> String {
    let err = stderr(out);
    assert!(!err.contains("panicked"), "the binary panicked:\n{err}");
    assert_eq!(
        out.status.code(),
        Some(1),
        "exit status must be 1; stderr:\n{err}"
    );
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "stderr must be exactly one line:\n{err}");
    let line = lines[0];
    eprintln!("refused as expected: {line}");
    let p = path.display().to_string();
    assert!(line.contains(&p), "the message must name {p}: {line}");
    // Look for the reason outside the path, whose file name may contain the same word.
    let lower = line.replace(&p, "").to_lowercase();
    assert!(
        what.iter().any(|w| lower.contains(&w.to_lowercase())),
        "the message must say what is wrong (one of {what:?}): {line}"
    );
    line.to_owned()
}

/// Names of the entries of `dir`, sorted.
#[must_use]
pub fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("list folder")
        .map(|e| {
            e.expect("folder entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    v.sort();
    v
}

/// Asserts that `dir` holds nothing: no output, no stray temporary file.
pub fn assert_empty_dir(dir: &Path) {
    let e = entries(dir);
    assert!(
        e.is_empty(),
        "{} must stay empty, holds {e:?}",
        dir.display()
    );
}

/// Asserts that `dir` holds exactly `names` (no output, no temporary file).
pub fn assert_dir_holds(dir: &Path, names: &[&str]) {
    let mut want: Vec<String> = names.iter().map(|s| (*s).to_owned()).collect();
    want.sort();
    assert_eq!(entries(dir), want, "unexpected files in {}", dir.display());
}

/// CRC-32 (IEEE 802.3, as PNG uses), bit by bit: tiny and fast enough for headers.
#[must_use]
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xffff_ffffu32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            let mask = (crc & 1).wrapping_neg();
            crc = (crc >> 1) ^ (0xedb8_8320 & mask);
        }
    }
    !crc
}

/// The PNG file signature.
pub const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

/// One PNG chunk: length, type, data, CRC over type and data.
#[must_use]
pub fn png_chunk(kind: &[u8; 4], data: &[u8]) -> Vec<u8> {
    let mut c = Vec::with_capacity(12 + data.len());
    c.extend_from_slice(&(data.len() as u32).to_be_bytes());
    c.extend_from_slice(kind);
    c.extend_from_slice(data);
    let mut crc_input = kind.to_vec();
    crc_input.extend_from_slice(data);
    c.extend_from_slice(&crc32(&crc_input).to_be_bytes());
    c
}

/// Signature plus an IHDR chunk for an 8-bit RGB `width x height` image, nothing more.
#[must_use]
pub fn png_header(width: u32, height: u32) -> Vec<u8> {
    let mut ihdr = Vec::with_capacity(13);
    ihdr.extend_from_slice(&width.to_be_bytes());
    ihdr.extend_from_slice(&height.to_be_bytes());
    // Bit depth 8, colour type 2 (RGB), compression 0, filter 0, interlace 0.
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    let mut png = PNG_SIGNATURE.to_vec();
    png.extend(png_chunk(b"IHDR", &ihdr));
    png
}
