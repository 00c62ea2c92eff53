//! Forward-pass timings of a slot's model at square sizes (`relight models
//! --bench`): the input is a deterministic smooth pattern with the slot's
//! channel count; one warm-up pass, then the median of `repeats` passes.

use std::time::Instant;

use super::session::Model;
use super::slots::{self, Slot};
use super::tiling::round_up;
use crate::error::Result;

/// Sizes benchmarked for `slot` (long side): 256 and 512, and 1024 for the re-shader.
#[must_use]
pub fn bench_sizes(slot: Slot) -> Vec<usize> {
    match slot {
        Slot::Reshade => vec![256, 512, 1024],
        _ => vec![256, 512],
    }
}

/// A smooth test input `[channels, side, side]` in \[0,1\].
#[must_use]
pub fn test_input(channels: usize, height: usize, width: usize) -> Vec<f32> {
    let mut v = Vec::with_capacity(channels * height * width);
    for c in 0..channels {
        for y in 0..height {
            for x in 0..width {
                let t = (x as f32 * 0.05 + y as f32 * 0.03 + c as f32).sin();
                v.push(0.5 + 0.4 * t);
            }
        }
    }
    v
}

/// One timing.
#[derive(Clone, Debug)]
pub struct Timing {
    /// Input height and width actually run (fixed-size models run at their size).
    pub size: (usize, usize),
    /// Median forward time in milliseconds.
    pub median_ms: f64,
}

/// Times `model` for `slot` at `side x side` (padded to `multiple`), the
/// median of `repeats` passes after one warm-up.
pub fn time_forward(
    model: &Model,
    slot: Slot,
    side: usize,
    multiple: usize,
    repeats: usize,
) -> Result<Timing> {
    let (h, w) =
        slots::fixed_size(model).unwrap_or((round_up(side, multiple), round_up(side, multiple)));
    let c = slots::input_channels(slot, model);
    let input = test_input(c, h, w);
    let shape = [1, c, h, w];
    model.run(&input, &shape)?;
    let mut times = Vec::with_capacity(repeats.max(1));
    for _ in 0..repeats.max(1) {
        let t0 = Instant::now();
        model.run(&input, &shape)?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    Ok(Timing {
        size: (h, w),
        median_ms: times[times.len() / 2],
    })
}
