//! The `relight` command line: a thin front end over the pipeline library.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
