//! `sef train`: one method on one map, fresh or resumed.

use std::io::IsTerminal;
use std::path::PathBuf;

use sef::files::FolderLock;
use sef::train::{Overrides, default_folder};
use sef::{Backend, Method, Run, TrainConfig};

use super::map_inspect::path_length_warnings;
use super::values::Utf8Path;

#[derive(clap::Args)]
pub struct Args {
    /// A TOML config with any hyper-parameter (flags override it).
    #[arg(long, value_parser = Utf8Path)]
    config: Option<PathBuf>,
    /// The map file [default: configs/maps/map1.toml].
    #[arg(long, value_parser = Utf8Path)]
    map: Option<PathBuf>,
    /// The method to train [default: z].
    #[arg(long, value_enum)]
    method: Option<Method>,
    /// Episodes per task per iteration, E [default: 8].
    #[arg(long)]
    rollouts: Option<usize>,
    /// Iterations to train [default: 1000].
    #[arg(long)]
    iterations: Option<usize>,
    /// Seed of every random number of the run (weights, starts, actions, share draws) [default: 0].
    #[arg(long)]
    seed: Option<u64>,
    /// Burn backend [default: flex].
    #[arg(long, value_enum)]
    backend: Option<Backend>,
    /// Write a checkpoint every K iterations, and at the end [default: 100].
    #[arg(long, value_name = "K")]
    checkpoint_every: Option<usize>,
    /// Output folder (default: artifacts/runs/<map>-<method>-e<E>-s<seed>).
    #[arg(long, value_parser = Utf8Path)]
    out: Option<PathBuf>,
    /// Continue the run in this folder from its latest checkpoint, with the settings it was
    /// trained with (an edited config.toml is refused, naming the keys). With it, only
    /// --iterations (to train further) and --backend change anything: the CPU backends, like
    /// any --threads, give the same results bit for bit.
    #[arg(long, value_parser = Utf8Path, conflicts_with_all = ["config", "map", "method", "rollouts", "seed", "out", "checkpoint_every"])]
    resume: Option<PathBuf>,
    /// Replace the run already in --out: it is moved aside to <out>.old-K, not deleted.
    #[arg(long, conflicts_with = "resume")]
    force: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// Trains, then prints one line: the run is saved (checkpoint and curves) before it.
pub fn run(args: Args, stop: &sef::Stop) -> sef::Result<()> {
    let progress = !args.quiet && std::io::stderr().is_terminal();
    let start = std::time::Instant::now();
    let (mut run, folder) = match args.resume {
        Some(dir) => sef::train::resume(&dir, args.iterations, args.backend)?,
        None => fresh_run(args)?,
    };
    let out = folder.path().to_path_buf();
    for w in path_length_warnings(&run.map, run.config.max_steps) {
        warn!("warning: {} ({})", w, run.map.name);
    }
    let (from_iteration, from_steps) = (run.iteration, run.env_steps);
    run.train_with_progress(&folder, stop, progress)?;
    // A resumed run says what this call trained, and where the run now stands.
    let resumed = if from_iteration > 0 {
        format!(" from iteration {from_iteration} to {}", run.iteration)
    } else {
        String::new()
    };
    outln!(
        "trained {} on {} for {} iterations{resumed} ({} env steps) in {:.1} s -> {}",
        run.config.method,
        run.map.name,
        run.iteration - from_iteration,
        run.env_steps - from_steps,
        start.elapsed().as_secs_f64(),
        out.display()
    )
}

/// The run the flags (over the config file's values) describe, and its output folder,
/// claimed and locked once everything is checked.
fn fresh_run(args: Args) -> sef::Result<(Run, FolderLock)> {
    let config = match &args.config {
        Some(path) => TrainConfig::load(path)?,
        None => TrainConfig::default(),
    };
    let config = Overrides {
        map: args.map,
        method: args.method,
        rollouts: args.rollouts,
        iterations: args.iterations,
        seed: args.seed,
        backend: args.backend,
        checkpoint_every: args.checkpoint_every,
    }
    .apply(config);
    let out = args.out.unwrap_or_else(|| default_folder(&config));
    let (run, folder, aside) = sef::train::fresh(config, &out, args.force)?;
    if let Some(aside) = aside {
        warn!("moved the run in {} aside to {}", out.display(), aside.display());
    }
    Ok((run, folder))
}
