//! `sef export`: a run's networks as a small model folder.

use std::path::{Path, PathBuf};

use super::values::Utf8Path;

#[derive(clap::Args)]
pub struct Args {
    /// A run folder or its checkpoint folder.
    #[arg(long, value_parser = Utf8Path)]
    checkpoint: PathBuf,
    /// The model folder to write.
    #[arg(long, value_parser = Utf8Path)]
    out: PathBuf,
}

/// Writes the model folder (networks and the run's config.toml), then names it.
pub fn run(args: Args) -> sef::Result<()> {
    let Args { checkpoint, out } = args;
    let run = sef::train::checkpoint::load(&checkpoint)?;
    sef::files::create_dir(&out)?;
    sef::train::checkpoint::export(&run, &out.join("checkpoint"))?;
    std::fs::copy(checkpoint_config(&checkpoint), out.join("config.toml")).map_err(|e| sef::Error::io(&out, e))?;
    outln!("wrote {}", out.display())
}

/// The config.toml of a run folder (or of the run above a checkpoint folder).
fn checkpoint_config(path: &Path) -> PathBuf {
    let direct = path.join("config.toml");
    if direct.is_file() {
        direct
    } else {
        path.parent().unwrap_or(path).join("config.toml")
    }
}
