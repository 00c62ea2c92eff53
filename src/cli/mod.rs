//! Command-line front end (DESIGN §5). Exit status: 0 success, 2 usage error
//! (clap), 1 input or processing error with one line naming the file.

mod args;
mod commands;
#[cfg(feature = "gui")]
mod gui;
mod models;

use std::process::ExitCode;
use std::sync::OnceLock;
use std::time::Instant;

use clap::Parser;

pub use args::Cli;

/// When the process started (`relight gui --bench-open` times from here).
static LAUNCHED: OnceLock<Instant> = OnceLock::new();

/// Parses the command line, runs it, and maps errors to exit codes.
pub fn main() -> ExitCode {
    LAUNCHED.get_or_init(Instant::now);
    // Rayon's workers named for profiles and `top -H` (unnamed, they take
    // the name of whichever job thread first used rayon). Fails only if a
    // pool was already built, which nothing has done yet.
    let _ = rayon::ThreadPoolBuilder::new()
        .thread_name(|i| format!("relight: rayon {i}"))
        .build_global();
    let cli = Cli::parse();
    match commands::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the error chain joined with ": " (file paths come last).
            eprintln!("relight: {}", format!("{e:#}").replace('\n', " "));
            ExitCode::from(1)
        }
    }
}
