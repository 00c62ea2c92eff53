//! Transfer functions between encoded (sRGB or gamma) values and linear light.
//!
//! All maths in relight happens in linear light (DESIGN §1). Inputs are decoded
//! with the exact sRGB curve by default; [`Transfer::Gamma`] reproduces the
//! paper's plain power curve (`--gamma 2.2`).

/// How 8/16-bit values map to linear light.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Transfer {
    /// The IEC 61966-2-1 sRGB curve (linear toe, 2.4 power).
    #[default]
    Srgb,
    /// A pure power curve `linear = encoded^gamma`.
    Gamma(f32),
}

impl Transfer {
    /// Encoded value in \[0,1\] to linear light.
    #[inline]
    #[must_use]
    pub fn to_linear(self, v: f32) -> f32 {
        match self {
            Transfer::Srgb => {
                if v <= 0.04045 {
                    v / 12.92
                } else {
                    ((v + 0.055) / 1.055).powf(2.4)
                }
            }
            Transfer::Gamma(g) => v.max(0.0).powf(g),
        }
    }

    /// Linear light to an encoded value; input is clamped to \[0,1\].
    #[inline]
    #[must_use]
    pub fn from_linear(self, v: f32) -> f32 {
        let v = v.clamp(0.0, 1.0);
        match self {
            Transfer::Srgb => {
                if v <= 0.003_130_8 {
                    v * 12.92
                } else {
                    1.055 * v.powf(1.0 / 2.4) - 0.055
                }
            }
            Transfer::Gamma(g) => v.powf(1.0 / g),
        }
    }

    /// Lookup table from each 8-bit code to linear light.
    #[must_use]
    pub fn lut_u8(self) -> Vec<f32> {
        (0..256).map(|i| self.to_linear(i as f32 / 255.0)).collect()
    }

    /// Lookup table from each 16-bit code to linear light.
    #[must_use]
    pub fn lut_u16(self) -> Vec<f32> {
        (0..65536)
            .map(|i| self.to_linear(i as f32 / 65535.0))
            .collect()
    }
}

/// Rec. 709 / sRGB luminance of linear RGB.
#[inline]
#[must_use]
pub fn luminance(c: [f32; 3]) -> f32 {
    0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
}

/// Linear value to an 8-bit code with the given transfer, rounded.
#[inline]
#[must_use]
pub fn encode_u8(t: Transfer, v: f32) -> u8 {
    (t.from_linear(v) * 255.0 + 0.5) as u8
}

/// [`encode_u8`] without a power per value: the 255 linear values where the
/// rounded code steps up, and a table of the code at the start of each of
/// [`Encoder8::CELLS`] equal cells of \[0,1\], so a value costs one table
/// read and (for sRGB, whose codes are never closer than a cell) at most one
/// comparison. The same codes as [`encode_u8`] but where `v` lies within
/// float rounding of a step.
#[derive(Clone, Debug)]
pub struct Encoder8 {
    steps: Vec<f32>,
    start: Vec<u8>,
}

impl Encoder8 {
    /// Cells of the start table: one is 6e-5 wide, a fifth of sRGB's
    /// narrowest code (near black, 3e-4).
    pub const CELLS: usize = 16384;

    /// The encoder of `t`.
    #[must_use]
    pub fn new(t: Transfer) -> Self {
        let steps: Vec<f32> = (1..256)
            .map(|c| t.to_linear((c as f32 - 0.5) / 255.0))
            .collect();
        let start = (0..Self::CELLS)
            .map(|i| {
                let v = i as f32 / Self::CELLS as f32;
                steps.partition_point(|&s| s <= v) as u8
            })
            .collect();
        Self { steps, start }
    }

    /// The 8-bit code of linear `v` (clamped; NaN is 0): the number of steps
    /// at or below `v`.
    #[inline]
    #[must_use]
    pub fn encode(&self, v: f32) -> u8 {
        if v.is_nan() || v <= 0.0 {
            return 0;
        }
        if v >= 1.0 {
            return 255;
        }
        let i = ((v * Self::CELLS as f32) as usize).min(Self::CELLS - 1);
        let mut c = usize::from(self.start[i]);
        // `v * CELLS` may round up to the next cell: step back if so.
        while c > 0 && self.steps[c - 1] > v {
            c -= 1;
        }
        while c < 255 && self.steps[c] <= v {
            c += 1;
        }
        c as u8
    }
}

/// Linear value to a 16-bit code with the given transfer, rounded.
#[inline]
#[must_use]
pub fn encode_u16(t: Transfer, v: f32) -> u16 {
    (t.from_linear(v) * 65535.0 + 0.5) as u16
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_step_encoder_gives_encode_u8s_codes() {
        for t in [Transfer::Srgb, Transfer::Gamma(2.2)] {
            let enc = Encoder8::new(t);
            let mut off = 0;
            for i in 0..=200_000 {
                let v = i as f32 / 200_000.0;
                let (a, b) = (enc.encode(v), encode_u8(t, v));
                assert!(a.abs_diff(b) <= 1, "{t:?} {v}: {a} vs {b}");
                off += usize::from(a != b);
            }
            assert!(off < 20, "{t:?}: {off} codes off by one");
            assert_eq!(enc.encode(-1.0), 0);
            assert_eq!(enc.encode(2.0), 255);
            assert_eq!(enc.encode(f32::NAN), 0);
        }
    }

    #[test]
    fn the_step_encoder_counts_the_steps_below() {
        for t in [Transfer::Srgb, Transfer::Gamma(2.2), Transfer::Gamma(1.0)] {
            let enc = Encoder8::new(t);
            let steps: Vec<f32> = (1..256)
                .map(|c| t.to_linear((c as f32 - 0.5) / 255.0))
                .collect();
            let mut values: Vec<f32> = (0..=300_000).map(|i| i as f32 / 300_000.0).collect();
            // Each step itself and its float neighbours, where rounding bites.
            for &s in &steps {
                values.extend([
                    s,
                    f32::from_bits(s.to_bits() - 1),
                    f32::from_bits(s.to_bits() + 1),
                ]);
            }
            for v in values {
                let want = steps.partition_point(|&s| s <= v) as u8;
                assert_eq!(enc.encode(v), want, "{t:?} {v}");
            }
        }
    }

    #[test]
    fn srgb_known_values() {
        let t = Transfer::Srgb;
        assert!((t.to_linear(0.5) - 0.214_041).abs() < 1e-5);
        assert_eq!(t.to_linear(0.0), 0.0);
        assert!((t.to_linear(1.0) - 1.0).abs() < 1e-6);
        assert!((Transfer::Gamma(2.2).to_linear(0.5) - 0.5f32.powf(2.2)).abs() < 1e-6);
    }

    #[test]
    fn u8_round_trip_is_exact() {
        for t in [Transfer::Srgb, Transfer::Gamma(2.2)] {
            let lut = t.lut_u8();
            for (i, &v) in lut.iter().enumerate() {
                assert_eq!(encode_u8(t, v) as usize, i);
            }
        }
    }

    proptest! {
        #[test]
        fn round_trip(v in 0.0f32..=1.0) {
            for t in [Transfer::Srgb, Transfer::Gamma(2.2)] {
                prop_assert!((t.to_linear(t.from_linear(v)) - v).abs() < 1e-4);
            }
        }
    }
}
