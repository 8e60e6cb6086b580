//! The `sef` binary: parses the command line and runs one command ([`cli`]).

use std::process::ExitCode;

use clap::Parser;

mod cli;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    match cli::Cli::try_parse() {
        Ok(cli) => cli.run(),
        // Also `--help` and `--version`, which clap hands back as errors.
        Err(e) => cli::exit::parse_failed(e),
    }
}
