//! The `sef` command line: parse arguments, call one command, print errors.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

mod cli;

use clap::{Parser, Subcommand};
use sef::env::Map;
use sef::evaluate::EvalStarts;
use sef::experiment::{ExperimentConfig, Shard};
use sef::{Backend, Method, Run, TrainConfig};

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "sef",
    version,
    about = "Sharing Experience Framework (Vuong et al., IJCAI-19) for multi-task RL"
)]
struct Cli {
    /// Threads of the process: a run's networks are evaluated and trained side by side on
    /// them (each network's arithmetic is the same on any number), and an experiment's runs
    /// share them [default: the machine's cores].
    #[arg(long, global = true, value_parser = at_least_one)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

/// A count flag's value: a whole number of at least 1.
fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        Ok(_) => Err("must be at least 1".into()),
        Err(e) => Err(e.to_string()),
    }
}

#[derive(Subcommand)]
enum Command {
    /// Train one method on one map; writes config.toml, curves.csv and checkpoint/ to --out.
    Train(TrainArgs),
    /// Run a grid of methods × rollouts × seeds (default: the paper's environment 1), then report.
    Experiment {
        /// Experiment config (TOML); without it, the built-in configs/paper/env1-gated.toml.
        config: Option<PathBuf>,
        /// Output folder (default: artifacts/experiments/<name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Runs at a time, never more than the runs left (default: the number of cores); the
        /// threads split evenly between them.
        #[arg(long, value_parser = at_least_one)]
        jobs: Option<usize>,
        /// Run only shard I of N (0-based), e.g. --shard $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT.
        #[arg(long)]
        shard: Option<Shard>,
        /// Seeds instead of the config's, e.g. 1-10 or 1,2,5 (the folder's experiment.toml
        /// records them, so a rerun needs the same flag).
        #[arg(long)]
        seeds: Option<sef::experiment::Seeds>,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
    },
    /// Aggregate runs into figures, tables and report.md (several folders merge, e.g. shards).
    Report {
        /// Experiment or run folders to aggregate.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Where to write (default: the first folder).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Evaluate a checkpoint's policies (a run folder or a checkpoint folder).
    Eval {
        /// A run folder or its checkpoint folder (or a model folder from `sef export`).
        #[arg(long)]
        checkpoint: PathBuf,
        /// Episodes per task from random starts (default 100); see --every-cell.
        #[arg(long, default_value_t = 100, value_parser = at_least_one)]
        episodes: usize,
        /// One episode from every free cell instead of random starts.
        #[arg(long)]
        every_cell: bool,
        /// Take the most likely action instead of sampling.
        #[arg(long)]
        greedy: bool,
        /// Seed of the evaluation's starts and sampled actions.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Backend to evaluate on (default: the one the run trained on).
        #[arg(long, value_enum)]
        backend: Option<Backend>,
    },
    /// Write a run's networks as a small model folder (half precision, no optimizer state).
    Export {
        /// A run folder or its checkpoint folder.
        #[arg(long)]
        checkpoint: PathBuf,
        /// The model folder to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw each task policy's most likely action per cell.
    ShowPolicy {
        /// A run folder, its checkpoint folder or a model folder.
        #[arg(long)]
        checkpoint: PathBuf,
        /// Folder for policy.png and policy.svg.
        #[arg(long)]
        out: PathBuf,
    },
    /// Time the training iteration on fixed cases, beside the per-sample reference
    /// computation of the same updates (one run, a reference iteration after every fourth
    /// measured one, so both are timed at the same stage of training).
    Bench {
        /// Measured iterations per case (after warm-up).
        #[arg(long, default_value_t = 20)]
        iterations: usize,
        /// Unmeasured iterations before the measured ones.
        #[arg(long, default_value_t = 3)]
        warmup: usize,
        /// Only cases whose name contains this (e.g. "map2 z E=24").
        #[arg(long)]
        only: Option<String>,
        /// Skip the reference computation.
        #[arg(long)]
        no_reference: bool,
        /// Backend to time.
        #[arg(long, value_enum, default_value_t = Backend::Flex)]
        backend: Backend,
        /// Time the scale cases instead: generated houses of 20x20 cells with 4 tasks,
        /// 40x40 with 8 and 60x60 with 10, Z-sharing, E = 24 (no reference).
        #[arg(long)]
        scale: bool,
    },
    /// List the backends compiled into this binary and whether each finds a device.
    Backends,
    /// Inspect map files.
    Map {
        #[command(subcommand)]
        command: MapCommand,
    },
}

#[derive(Subcommand)]
enum MapCommand {
    /// Validate a map and print its summary; warn where episodes are too short for its paths.
    Check {
        /// The map file (TOML).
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
        file: PathBuf,
        /// Folder for the pictures.
        #[arg(long, default_value = "artifacts/maps")]
        out: PathBuf,
    },
}

#[derive(clap::Args)]
struct TrainArgs {
    /// A TOML config with any hyper-parameter (flags override it).
    #[arg(long)]
    config: Option<PathBuf>,
    /// The map file [default: configs/maps/map1.toml].
    #[arg(long)]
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
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run in this folder from its latest checkpoint (other flags are ignored).
    #[arg(long, conflicts_with_all = ["config", "map", "method", "rollouts", "seed", "out", "checkpoint_every"])]
    resume: Option<PathBuf>,
    /// Replace the run already in --out: it is moved aside to <out>.old-K, not deleted.
    #[arg(long, conflicts_with = "resume")]
    force: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

fn train(args: TrainArgs) -> sef::Result<()> {
    let progress = !args.quiet && std::io::stderr().is_terminal();
    let start = std::time::Instant::now();
    let (mut run, folder) = match args.resume {
        Some(dir) => sef::train::resume(&dir, args.iterations, args.backend)?,
        None => fresh_run(args)?,
    };
    let out = folder.path().to_path_buf();
    for w in cli::map_inspect::path_length_warnings(&run.map, run.config.max_steps) {
        eprintln!("warning: {} ({})", w, run.map.name);
    }
    run.train_with_progress(&folder, progress)?;
    println!(
        "trained {} on {} for {} iterations ({} env steps) in {:.1} s -> {}",
        run.config.method,
        run.map.name,
        run.iteration,
        run.env_steps,
        start.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}

fn fresh_run(args: TrainArgs) -> sef::Result<(Run, sef::files::FolderLock)> {
    let mut config = match &args.config {
        Some(path) => TrainConfig::load(path)?,
        None => TrainConfig::default(),
    };
    if let Some(v) = args.map {
        config.map = v;
    }
    config.map = sef::files::normalize(&config.map);
    if let Some(v) = args.method {
        config.method = v;
    }
    if let Some(v) = args.rollouts {
        config.rollouts = v;
    }
    if let Some(v) = args.iterations {
        config.iterations = v;
    }
    if let Some(v) = args.seed {
        config.seed = v;
    }
    if let Some(v) = args.backend {
        config.backend = v;
    }
    if let Some(v) = args.checkpoint_every {
        config.checkpoint_every = v;
    }
    let out = args.out.unwrap_or_else(|| {
        let map = config
            .map
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        PathBuf::from(format!(
            "artifacts/runs/{map}-{}-e{}-s{}",
            config.method, config.rollouts, config.seed
        ))
    });
    // Everything is checked before the folder is claimed.
    let run = Run::new(config)?;
    let (folder, aside) = sef::train::claim_fresh_folder(&out, args.force)?;
    if let Some(aside) = aside {
        eprintln!("moved the run in {} aside to {}", out.display(), aside.display());
    }
    Ok((run, folder))
}

fn run(cli: Cli) -> sef::Result<()> {
    match cli.command {
        Command::Train(args) => train(args),
        Command::Experiment {
            config,
            out,
            jobs,
            shard,
            seeds,
            quiet,
        } => {
            let mut cfg = match &config {
                Some(path) => ExperimentConfig::load(path)?,
                None => ExperimentConfig::builtin(),
            };
            if let Some(sef::experiment::Seeds(seeds)) = seeds {
                cfg.seeds = seeds;
            }
            let out = out.unwrap_or_else(|| PathBuf::from("artifacts/experiments").join(&cfg.name));
            let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let shard = shard.unwrap_or(Shard::ALL);
            let start = std::time::Instant::now();
            let ran = sef::experiment::run(&cfg, &out, jobs, shard, !quiet && std::io::stderr().is_terminal())?;
            println!(
                "{}: ran {} runs in {:.1} s -> {}",
                cfg.name,
                ran.done.len(),
                start.elapsed().as_secs_f64(),
                out.display()
            );
            if shard == Shard::ALL {
                let report = sef::experiment::report(std::slice::from_ref(&out), &out)?;
                for w in &report.warnings {
                    eprintln!("warning: {w}");
                }
                println!("report: {}", out.join(&report.files[report.files.len() - 1]).display());
            } else {
                println!(
                    "shard {}/{} done; run `sef report {}` once every shard has finished",
                    shard.index,
                    shard.count,
                    out.display()
                );
            }
            Ok(())
        }
        Command::Report { dirs, out } => {
            let out = out.unwrap_or_else(|| dirs[0].clone());
            let report = sef::experiment::report(&dirs, &out)?;
            for w in &report.warnings {
                eprintln!("warning: {w}");
            }
            for f in report.files {
                println!("wrote {}", out.join(f).display());
            }
            Ok(())
        }
        Command::Eval {
            checkpoint,
            episodes,
            every_cell,
            greedy,
            seed,
            backend,
        } => {
            let mut run = sef::train::checkpoint::load_with(&checkpoint, backend)?;
            let starts = if every_cell {
                EvalStarts::EveryCell
            } else {
                EvalStarts::Random(episodes)
            };
            let evals = sef::evaluate::evaluate(&mut run, starts, greedy, seed)?;
            println!(
                "{} on {}, iteration {} ({}, {}):",
                run.config.method,
                run.map.name,
                run.iteration,
                if greedy { "greedy" } else { "stochastic" },
                if every_cell {
                    "one episode from every free cell".to_string()
                } else {
                    format!("{episodes} random starts, seed {seed}")
                }
            );
            println!("task,episodes,success_rate,redundant_steps,return");
            for e in evals {
                println!(
                    "{},{},{:.4},{:.4},{:.4}",
                    e.task, e.episodes, e.stats.success_rate, e.stats.redundant_steps, e.stats.mean_return
                );
            }
            Ok(())
        }
        Command::Backends => {
            for b in Backend::compiled() {
                // A one-element reduction proves the device works.
                let status = match b.device() {
                    Ok(d) => match std::panic::catch_unwind(|| {
                        burn::tensor::Tensor::<1>::ones([1], &d).sum().into_scalar::<f32>()
                    }) {
                        Ok(_) => format!("ok ({d:?})"),
                        Err(_) => "compiled in, but no usable device found".to_string(),
                    },
                    Err(e) => e.to_string(),
                };
                println!("{b}: {status}");
            }
            Ok(())
        }
        Command::Bench {
            iterations,
            warmup,
            only,
            no_reference,
            backend,
            scale,
        } => {
            let cases = if scale {
                cli::bench::scale_cases()?
            } else {
                // The source tree's maps, so `sef bench` runs from any folder.
                cli::bench::default_cases(std::path::Path::new(concat!(
                    env!("CARGO_MANIFEST_DIR"),
                    "/configs/maps"
                )))?
            };
            let cases: Vec<_> = cases
                .into_iter()
                .filter(|c| only.as_ref().is_none_or(|o| c.name.contains(o.as_str())))
                .collect();
            println!(
                "sef bench on {backend}, {} threads: {} cases, {warmup} warm-up + {iterations} measured iterations each (medians)",
                rayon::current_num_threads(),
                cases.len()
            );
            let reference = !no_reference && !scale;
            print!(
                "{}",
                cli::bench::run(&cases, backend, warmup, iterations, reference, |c| eprintln!("  {c}"))?
            );
            Ok(())
        }
        Command::Export { checkpoint, out } => {
            let run = sef::train::checkpoint::load(&checkpoint)?;
            sef::train::checkpoint::export(&run, &out)?;
            println!("wrote {}", out.display());
            Ok(())
        }
        Command::ShowPolicy { checkpoint, out } => {
            let mut run = sef::train::checkpoint::load(&checkpoint)?;
            cli::show_policy::show_policy(&mut run, &out)?;
            println!("wrote {}", out.join("policy.png").display());
            Ok(())
        }
        Command::Map {
            command: MapCommand::House { side, tasks },
        } => {
            print!("{}", sef::env::house(side, tasks)?);
            Ok(())
        }
        Command::Map {
            command: MapCommand::Check { file, max_steps },
        } => {
            let map = Map::load(&file)?;
            print!("{}", cli::map_inspect::summary(&map));
            for w in cli::map_inspect::path_length_warnings(&map, max_steps) {
                println!("warning: {w}");
            }
            if let Some(table) = &map.start_table {
                let starts = sef::env::StartSchedule::load_table(&map, table)?;
                println!(
                    "  start table {}: {} starts per iteration",
                    table.display(),
                    starts.max_episodes()
                );
            }
            println!("ok: {} is a valid map", file.display());
            Ok(())
        }
        Command::Map {
            command: MapCommand::Show { file, out },
        } => {
            let map = Map::load(&file)?;
            for name in cli::map_inspect::pictures(&map, &out)? {
                println!("wrote {}", out.join(name).display());
            }
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Before any tensor work: the global pool can only be set once.
    let threads = cli
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if let Err(e) = sef::cpu::configure(threads) {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    // Ctrl-C / SIGTERM: finish the iteration, write a checkpoint, exit.
    if let Err(e) = ctrlc::set_handler(|| sef::train::STOP.store(true, std::sync::atomic::Ordering::Relaxed)) {
        eprintln!("warning: no SIGINT/SIGTERM handler ({e}); an interrupt loses the work since the last checkpoint");
    }
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e @ sef::Error::Interrupted(_)) => {
            eprintln!("{e}");
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
