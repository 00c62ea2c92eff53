//! Reading `.npy` arrays (little-endian `float32`, C order; NumPy format
//! versions 1–3), for running a model on a saved tensor (`relight
//! infer-npy`, used by the backend-comparison tests and for debugging
//! exported models). Writing is [`crate::export::save_npy`].

use std::path::Path;

use crate::error::{Error, Result};

/// Largest array accepted (1 GiB of data).
const MAX_BYTES: usize = 1 << 30;

fn bad(path: &Path, reason: impl Into<String>) -> Error {
    Error::Decode {
        path: path.to_owned(),
        reason: reason.into(),
    }
}

/// Reads a `float32` `.npy` file: `(shape, values)`.
pub fn load_npy(path: &Path) -> Result<(Vec<usize>, Vec<f32>)> {
    let bytes = std::fs::read(path).map_err(|io| Error::Read {
        path: path.to_owned(),
        io,
    })?;
    parse_npy(&bytes).map_err(|r| bad(path, r))
}

/// Parses the bytes of a `float32` `.npy` file.
pub fn parse_npy(bytes: &[u8]) -> std::result::Result<(Vec<usize>, Vec<f32>), String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not an .npy file (bad magic)".into());
    }
    let (header_len, start): (usize, usize) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err("truncated .npy header".into());
            }
            let n = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
            (n as usize, 12)
        }
        v => return Err(format!("unsupported .npy version {v}")),
    };
    let end = start
        .checked_add(header_len)
        .filter(|&e| e <= bytes.len())
        .ok_or("truncated .npy header")?;
    let header = std::str::from_utf8(&bytes[start..end]).map_err(|_| "header is not text")?;
    let compact: String = header.chars().filter(|c| !c.is_whitespace()).collect();
    if !compact.contains("'descr':'<f4'") {
        return Err(format!(
            "only little-endian float32 ('<f4') is supported: {}",
            header.trim()
        ));
    }
    if compact.contains("'fortran_order':True") {
        return Err("Fortran-ordered arrays are not supported".into());
    }
    let shape_text = compact
        .split("'shape':(")
        .nth(1)
        .and_then(|r| r.split(')').next())
        .ok_or("header has no shape")?;
    let shape = shape_text
        .split(',')
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<usize>()
                .map_err(|_| format!("bad dimension '{s}'"))
        })
        .collect::<std::result::Result<Vec<usize>, String>>()?;
    let count = shape
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .filter(|&n| n.saturating_mul(4) <= MAX_BYTES)
        .ok_or("array too large")?;
    let data = &bytes[end..];
    if data.len() != count * 4 {
        return Err(format!(
            "data is {} bytes but the shape {shape:?} needs {}",
            data.len(),
            count * 4
        ));
    }
    let values = data
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Ok((shape, values))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_with_the_writer() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        let data: Vec<f32> = (0..24).map(|i| i as f32 * 0.5).collect();
        crate::export::save_npy(&data, &[1, 2, 3, 4], &p).unwrap();
        let (shape, back) = load_npy(&p).unwrap();
        assert_eq!(shape, vec![1, 2, 3, 4]);
        assert_eq!(back, data);
    }

    #[test]
    fn rejects_garbage() {
        assert!(parse_npy(b"hello").is_err());
        assert!(parse_npy(b"\x93NUMPY\x01\x00\xff\xff{").is_err());
        let mut ok = b"\x93NUMPY\x01\x00".to_vec();
        let h = "{'descr': '<f8', 'fortran_order': False, 'shape': (1,), }\n";
        ok.extend_from_slice(&(h.len() as u16).to_le_bytes());
        ok.extend_from_slice(h.as_bytes());
        ok.extend_from_slice(&[0; 8]);
        assert!(parse_npy(&ok).unwrap_err().contains("float32"));
    }
}
