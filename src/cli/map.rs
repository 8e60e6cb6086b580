//! `sef map check`, `house` and `show`: inspect a map file, or generate one
//! ([`super::map_inspect`] holds what they compute).

use std::path::PathBuf;

use sef::env::Map;

use super::map_inspect::{path_length_warnings, pictures, summary};
use super::values::Utf8Path;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: MapCommand,
}

#[derive(clap::Subcommand)]
enum MapCommand {
    /// Validate a map and print its summary; warn where episodes are too short for its paths.
    Check {
        /// The map file (TOML).
        #[arg(value_parser = Utf8Path)]
        file: PathBuf,
        /// The episode length to check the shortest paths against (the train config's
        /// `max_steps`).
        #[arg(long, default_value_t = sef::env::Rules::default().max_steps)]
        max_steps: usize,
    },
    /// Print a generated map (TOML): a SIDE x SIDE house of 10-cell rooms with doors and
    /// TASKS goals at room centres, spread over the house (`sef bench --scale` uses these).
    House {
        /// Cells along each side of the interior (2-200).
        side: usize,
        /// Tasks, one goal each (1-10, at most one per room).
        tasks: usize,
    },
    /// Render the map, its oracle regions and distance fields as PNG and SVG.
    Show {
        /// The map file (TOML).
        #[arg(value_parser = Utf8Path)]
        file: PathBuf,
        /// Folder for the pictures.
        #[arg(long, default_value = "artifacts/maps", value_parser = Utf8Path)]
        out: PathBuf,
    },
}

pub fn run(args: Args) -> sef::Result<()> {
    match args.command {
        MapCommand::Check { file, max_steps } => check(&file, max_steps),
        MapCommand::House { side, tasks } => out!("{}", sef::env::house(side, tasks)?),
        MapCommand::Show { file, out } => {
            let map = Map::load(&file)?;
            for name in pictures(&map, &out)? {
                outln!("wrote {}", out.join(name).display())?;
            }
            Ok(())
        }
    }
}

/// Loads and validates the map (and its start table), printing its summary and warnings.
fn check(file: &std::path::Path, max_steps: usize) -> sef::Result<()> {
    let map = Map::load(file)?;
    out!("{}", summary(&map))?;
    for w in path_length_warnings(&map, max_steps) {
        outln!("warning: {w}")?;
    }
    if let Some(table) = &map.start_table {
        let starts = sef::env::StartSchedule::load_table(&map, table)?;
        outln!(
            "  start table {}: {} starts per iteration",
            table.display(),
            starts.max_episodes()
        )?;
    }
    outln!("ok: {} is a valid map", file.display())
}
