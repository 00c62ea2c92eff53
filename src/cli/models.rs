//! `relight models`: the inference backend, each slot's stage and model
//! (tensors as the model declares them, contract check), and with
//! `--bench` forward-pass timings. Also the hidden `relight infer-npy`.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Args;
use relight::infer::backend::{self, BackendChoice};
use relight::infer::bench::{bench_sizes, time_forward};
use relight::infer::builtin::INTRINSIC_SIZE;
use relight::infer::stages::backend_choice;
use relight::infer::{build_stages, Config, Slot};
use relight::pipeline::timing::time_first_analysis;
use relight::pipeline::{Options, Stages};

#[derive(Debug, Args)]
pub struct ModelsArgs {
    /// Time one forward pass of each loaded model at 256x256 and 512x512
    /// (and 1024x1024 for the re-shader), and the editor's whole first
    /// analysis of a 2000x1333 background and its object, step by step:
    /// medians of --repeats passes after a warm-up.
    #[arg(long)]
    pub bench: bool,
    /// Passes per size for --bench.
    #[arg(long, value_name = "N", default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub repeats: u32,
}

#[derive(Debug, Args)]
pub struct InferNpyArgs {
    /// The ONNX model.
    #[arg(long, value_name = "M.onnx")]
    pub onnx: PathBuf,
    /// Input tensor 0 (.npy, float32).
    #[arg(long, value_name = "IN.npy")]
    pub input: PathBuf,
    /// Where output tensor 0 is written (.npy, float32).
    #[arg(long, value_name = "OUT.npy")]
    pub output: PathBuf,
}

/// Prints the backend and every slot; exits 1 when a configured model failed.
#[allow(clippy::print_stdout)]
pub fn models_cmd(a: &ModelsArgs, cfg: &Config, flag: Option<BackendChoice>) -> Result<()> {
    let choice = backend_choice(cfg, flag);
    match backend::init(choice, cfg.onnxruntime.as_deref()) {
        Ok(info) => {
            println!("backend: {} (asked: {choice})", info.label());
            for n in &info.notes {
                println!("  note: {n}");
            }
        }
        Err(e) => println!("backend: unavailable ({e})"),
    }
    match &cfg.source {
        Some(p) => println!("config: {}", p.display()),
        None => println!(
            "config: none (defaults; the default file is {})",
            Config::default_path().map_or("unknown".into(), |p| p.display().to_string())
        ),
    }
    let setup = build_stages(cfg, flag);
    let mut failed = 0usize;
    for s in &setup.slots {
        println!();
        match &s.model_source {
            Some(src) => println!("{}: model {}", s.slot, src.display()),
            None => println!("{}: built-in ({})", s.slot, s.stage),
        }
        println!("  contract: {}", s.slot.contract());
        if let Some(m) = &s.model {
            for t in m.inputs() {
                println!("  input:  {t}");
            }
            for t in m.outputs() {
                println!("  output: {t}");
            }
            println!("  provider: {}", m.provider());
            if m.planned_per_size_only() {
                println!(
                    "  note: tract cannot analyse this model for symbolic sizes; it plans each \
                     input size on first use, and a size it cannot plan falls back to the built-in"
                );
            }
        }
        match &s.error {
            Some(e) => {
                failed += 1;
                println!("  status: NOT USED, built-in runs instead: {e}");
            }
            None if s.model.is_some() => println!("  status: ok, fits the contract"),
            None => {}
        }
        if a.bench && s.error.is_none() {
            if let Some(m) = &s.model {
                let multiple = cfg.slot(s.slot).multiple_or(s.slot);
                let mut parts = Vec::new();
                for side in bench_sizes(s.slot) {
                    match time_forward(m, s.slot, side, multiple, a.repeats as usize) {
                        Ok(t) => {
                            parts.push(format!("{}x{} {:.1} ms", t.size.1, t.size.0, t.median_ms))
                        }
                        Err(e) => parts.push(format!("{side}x{side} failed ({e})")),
                    }
                }
                println!("  forward: {}", parts.join(", "));
            }
        }
    }
    if a.bench {
        first_analysis_bench(&setup.stages, a.repeats as usize)?;
    }
    if failed > 0 {
        bail!(
            "{failed} of {} model slots could not use their configured model (see above)",
            Slot::ALL.len()
        );
    }
    Ok(())
}

/// The editor's whole first analysis of a 2000x1333 background and its
/// object ([`relight::pipeline::timing`]), step by step, with the stages
/// the slots above run.
#[allow(clippy::print_stdout)]
fn first_analysis_bench(stages: &Stages, repeats: usize) -> Result<()> {
    let opts = Options::default();
    let t = time_first_analysis(stages, &opts, (2000, 1333), INTRINSIC_SIZE, repeats)?;
    println!();
    println!(
        "first analysis ({}x{} background at {} px, object crop at {} px; median of {repeats}):",
        t.background.0, t.background.1, opts.light_size, INTRINSIC_SIZE
    );
    for s in &t.steps {
        println!(
            "  {} {:?} ({}x{}): {:.1} ms",
            s.part, s.step, s.size.0, s.size.1, s.median_ms
        );
    }
    println!(
        "  total: {:.1} ms (the first, warm-up pass: {:.1} ms)",
        t.total_ms, t.first_pass_ms
    );
    Ok(())
}

/// Runs one model on an `.npy` tensor (no adapter); reports the backend on stderr.
pub fn infer_npy_cmd(a: &InferNpyArgs, cfg: &Config, flag: Option<BackendChoice>) -> Result<()> {
    let info = backend::init(backend_choice(cfg, flag), cfg.onnxruntime.as_deref())?;
    eprintln!("backend: {}", info.label());
    relight::infer::run_npy(&a.onnx, &a.input, &a.output)?;
    Ok(())
}
