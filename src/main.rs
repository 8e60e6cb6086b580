//! The `sef` command line: parse arguments, call one command, print errors.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use sef::env::Map;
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
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train one method on one map; writes config.toml, curves.csv and checkpoint/ to --out.
    Train(TrainArgs),
    /// Inspect map files.
    Map {
        #[command(subcommand)]
        command: MapCommand,
    },
}

#[derive(Subcommand)]
enum MapCommand {
    /// Validate a map and print its summary.
    Check { file: PathBuf },
    /// Render the map, its oracle regions and distance fields as PNG and SVG.
    Show {
        file: PathBuf,
        #[arg(long, default_value = "artifacts/maps")]
        out: PathBuf,
    },
}

#[derive(clap::Args)]
struct TrainArgs {
    /// A TOML config with any hyper-parameter (flags override it).
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long)]
    map: Option<PathBuf>,
    #[arg(long, value_enum)]
    method: Option<Method>,
    /// Episodes per task per iteration (E).
    #[arg(long)]
    rollouts: Option<usize>,
    #[arg(long)]
    iterations: Option<usize>,
    #[arg(long)]
    seed: Option<u64>,
    #[arg(long, value_enum)]
    backend: Option<Backend>,
    /// Output folder (default: artifacts/runs/<map>-<method>-e<E>-s<seed>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run the plain per-sample reference computation instead of the fast path.
    #[arg(long)]
    plain: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

fn train(args: TrainArgs) -> sef::Result<()> {
    let mut config = match &args.config {
        Some(path) => TrainConfig::load(path)?,
        None => TrainConfig::default(),
    };
    if let Some(v) = args.map {
        config.map = v;
    }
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
    if args.plain {
        config.fast = false;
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
    let mut run = Run::new(config)?;
    let progress = !args.quiet && std::io::stderr().is_terminal();
    let start = std::time::Instant::now();
    run.train(&out, progress)?;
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

fn run(cli: Cli) -> sef::Result<()> {
    match cli.command {
        Command::Train(args) => train(args),
        Command::Map {
            command: MapCommand::Check { file },
        } => {
            let map = Map::load(&file)?;
            print!("{}", sef::mapinfo::summary(&map));
            println!("ok: {} is a valid map", file.display());
            Ok(())
        }
        Command::Map {
            command: MapCommand::Show { file, out },
        } => {
            let map = Map::load(&file)?;
            for name in sef::mapinfo::pictures(&map, &out)? {
                println!("wrote {}", out.join(name).display());
            }
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
