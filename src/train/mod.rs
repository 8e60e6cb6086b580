//! A training run: config, seeds, the iteration loop, progress, `curves.csv`, checkpoints.

pub mod checkpoint;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::agent::{Agent, memory_estimate};
use crate::backend::Backend;
use crate::config::{Starts, TrainConfig};
use crate::cpu::on_busy_pool;
use crate::env::{DistanceField, Map, Oracle, StartSchedule, StartTable, distance_fields};
use crate::error::{Error, Result};
use crate::files::{FolderLock, lock_folder, move_aside, normalize, write_atomic};
use crate::iteration::{IterationLog, Method, Streams, World, iterate};
use crate::losses::Layout;
use crate::provenance::{Identity, RUN_RECORD, RunRecord, changed_keys};
use crate::sharing::z::pairs;

/// Set by the CLI's SIGINT/SIGTERM handler: runs stop cleanly after their next iteration.
pub static STOP: AtomicBool = AtomicBool::new(false);

/// Whether a stop was requested.
pub fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// A point where work that writes nothing half-done may stop: `Interrupted` once a stop was
/// requested, saying what `doing` was (e.g. "the report").
pub fn stop_point(doing: &str) -> Result<()> {
    if stop_requested() {
        return Err(Error::Interrupted(format!(
            "{doing} stopped; every file it wrote is complete"
        )));
    }
    Ok(())
}

/// Writes each table into `out` atomically.
fn write_tables(out: &Path, tables: Vec<(&'static str, String)>) -> Result<()> {
    for (name, text) in tables {
        write_atomic(&out.join(name), text.as_bytes())?;
    }
    Ok(())
}

/// Above this many bytes of checkpoint, a run saves in place rather than holding a second
/// copy of its parameters and mean squares while a thread writes them (the paper's maps:
/// 6-17 MB; a generated 40 × 40 house with 8 tasks: about 150 MB).
const BACKGROUND_SAVE_AT_MOST: usize = 64 << 20;

/// The periodic saves of a run, each written on a thread of its own while training goes
/// on: the run's thread serialises the tables and the checkpoint (a few ms), the thread
/// writes them (files, fsyncs, renames and the previous checkpoint's removal: 20-75 ms a
/// save on this project's machines, half of it waiting on the disk, measured: 7% of a map 2
/// run). At most one save is in flight; every file is still written atomically, so a run
/// killed at any moment resumes from the last complete checkpoint.
#[derive(Default)]
struct Writer(Option<std::thread::JoinHandle<Result<()>>>);

impl Writer {
    /// Saves `run` into `out` in the background, once the save in flight is done (its
    /// failure, if any, is returned here).
    fn start(&mut self, run: &Run, out: &Path) -> Result<()> {
        self.finish()?;
        if checkpoint::staged_size(run) > BACKGROUND_SAVE_AT_MOST {
            return run.save(out);
        }
        let (tables, files) = (run.tables(), checkpoint::stage(run)?);
        let out = out.to_path_buf();
        self.0 = Some(std::thread::spawn(move || {
            write_tables(&out, tables)?;
            checkpoint::write(files.into_iter().map(Ok), &out.join("checkpoint"))
        }));
        Ok(())
    }

    /// Waits for the save in flight, if any, and returns how it went.
    fn finish(&mut self) -> Result<()> {
        match self.0.take().map(|save| save.join()) {
            None => Ok(()),
            Some(Ok(saved)) => saved,
            Some(Err(panic)) => std::panic::resume_unwind(panic),
        }
    }
}

/// Stream ids of the run's generators, all seeded from the run's seed.
const INIT_STREAM: u64 = 1;
const ACTION_STREAM: u64 = 2;
const SHARE_STREAM: u64 = 3;

/// Columns of `curves.csv`: one row per iteration per task.
pub const CURVE_HEADER: &str = "iteration,env_steps,task,redundant_steps,redundant_steps_code,return,success_rate,policy_batch,shared_in,own_clipped,policy_loss,value_loss";

/// Columns of `zmaps.csv`: raw Z_ij(share|s) on every free cell at recorded iterations.
pub const ZMAP_HEADER: &str = "iteration,task_i,task_j,x,y,z_share";

/// A run in progress: everything that changes from iteration to iteration lives here, so a
/// checkpoint of it resumes exactly.
pub struct Run {
    pub config: TrainConfig,
    pub map: Map,
    pub fields: Vec<DistanceField>,
    pub oracle: Option<Oracle>,
    pub starts: StartSchedule,
    pub agent: Agent,
    pub actions: ChaCha8Rng,
    pub shares: ChaCha8Rng,
    /// The start table's text (`starts = "table"`).
    pub start_table: Option<StartTable>,
    /// Completed iterations.
    pub iteration: usize,
    /// Cumulative transitions over all tasks (the paper's x-axis).
    pub env_steps: u64,
    /// `curves.csv` rows written so far (without header).
    pub curves: String,
    /// `zmaps.csv` rows (without header).
    pub zmaps: String,
    /// False for a run loaded from a model export (no optimizer state): training it further
    /// would not continue the original run.
    pub resumable: bool,
    /// How the losses' targets are laid out: per row (training) or per sample, the
    /// reference computation that `sef bench` and the tests compare training with. Not a
    /// setting of the run: both give the same updates.
    pub layout: Layout,
}

/// What a run of `config` needs of its world beyond the networks, checked before any network
/// is made (and, for every cell of an experiment, before its first run trains): the oracle
/// (a map without regions has none to read), the start schedule (spec §1.4) and that it has
/// starts for `rollouts` episodes, and a second task for Z.
pub fn world_parts(
    config: &TrainConfig,
    map: &Map,
    fields: &[DistanceField],
    table: Option<&StartTable>,
) -> Result<(Option<Oracle>, StartSchedule)> {
    if config.method == Method::Z && map.n_tasks() < 2 {
        return Err(Error::invalid(
            "config field `method`",
            format!(
                "z learns when to share between tasks, and map {} has one task",
                map.name
            ),
        ));
    }
    let oracle = match config.method {
        Method::Oracle => Some(Oracle::new(map, fields, config.oracle).ok_or_else(|| {
            Error::invalid(
                "config field `oracle`",
                format!("map {} has no regions; use \"auto\" or \"computed\"", map.name),
            )
        })?),
        _ => None,
    };
    let starts = match (config.starts, table) {
        (Starts::Table, Some(t)) => StartSchedule::parse_table(map, &t.text, &t.origin)?,
        (Starts::Table, None) => {
            return Err(Error::invalid(
                "config field `starts`",
                format!("no start table read for map {}", map.name),
            ));
        }
        (Starts::Seeded, _) => StartSchedule::seeded(map, config.seed),
    };
    if config.rollouts > starts.max_episodes() {
        return Err(Error::invalid(
            "config field `rollouts`",
            format!(
                "the start table has {} starts per iteration, fewer than rollouts = {}",
                starts.max_episodes(),
                config.rollouts
            ),
        ));
    }
    Ok((oracle, starts))
}

/// Makes `out` ready for a fresh run and locks it. A folder that holds a run (its config or
/// a checkpoint) is refused, with the command that continues it, unless `force`, which moves
/// that run aside to `out.old-K` (nothing is deleted) and says where it went.
pub fn claim_fresh_folder(out: &Path, force: bool) -> Result<(FolderLock, Option<PathBuf>)> {
    let lock = lock_folder(out)?;
    let holds_run = out.join("config.toml").exists() || checkpoint::resolve(out).is_ok();
    if !holds_run {
        return Ok((lock, None));
    }
    let d = out.display();
    if !force {
        let export = checkpoint::resolve(out).is_ok_and(|c| !checkpoint::is_training(&c));
        let how = if export {
            "holds a model export, which cannot resume training; choose another --out".to_string()
        } else {
            format!("holds a run already; continue it with `sef train --resume {d}`")
        };
        return Err(Error::invalid(
            d.to_string(),
            format!("{how}, or add --force to move it aside and start afresh"),
        ));
    }
    // Renamed with its lock: the fresh run makes and locks a new folder.
    let aside = move_aside(out)?;
    drop(lock);
    Ok((lock_folder(out)?, Some(aside)))
}

/// What `sef train`'s flags (and the arguments of the Python binding's `sef.train`) set over
/// the values of a config file; None keeps the file's value, or the default.
#[derive(Clone, Debug, Default)]
pub struct Overrides {
    pub map: Option<PathBuf>,
    pub method: Option<Method>,
    pub rollouts: Option<usize>,
    pub iterations: Option<usize>,
    pub seed: Option<u64>,
    pub backend: Option<Backend>,
    pub checkpoint_every: Option<usize>,
}

impl Overrides {
    /// `config` with these values set and its map path normalised (the run records it, so
    /// `configs/paper/../maps/map1.toml` and `configs/maps/map1.toml` are one run).
    pub fn apply(self, mut config: TrainConfig) -> TrainConfig {
        if let Some(v) = self.map {
            config.map = v;
        }
        config.map = normalize(&config.map);
        if let Some(v) = self.method {
            config.method = v;
        }
        if let Some(v) = self.rollouts {
            config.rollouts = v;
        }
        if let Some(v) = self.iterations {
            config.iterations = v;
        }
        if let Some(v) = self.seed {
            config.seed = v;
        }
        if let Some(v) = self.backend {
            config.backend = v;
        }
        if let Some(v) = self.checkpoint_every {
            config.checkpoint_every = v;
        }
        config
    }
}

/// The folder of a fresh run when none is named: `artifacts/runs/<map>-<method>-e<E>-s<seed>`.
pub fn default_folder(config: &TrainConfig) -> PathBuf {
    let map = config
        .map
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    PathBuf::from(format!(
        "artifacts/runs/{map}-{}-e{}-s{}",
        config.method, config.rollouts, config.seed
    ))
}

/// A fresh run of `config` ([`Run::new`]) and its folder `out`, claimed and locked once
/// everything is checked ([`claim_fresh_folder`]), with where a run already there was moved
/// (`force`).
pub fn fresh(config: TrainConfig, out: &Path, force: bool) -> Result<(Run, FolderLock, Option<PathBuf>)> {
    let run = Run::new(config)?;
    let (folder, aside) = claim_fresh_folder(out, force)?;
    Ok((run, folder, aside))
}

/// Locks run folder `dir` and loads its run from the latest checkpoint, to train on. The
/// folder's `config.toml` may change what does not change results (`iterations`, never
/// below those completed; `backend`: the CPU backends give the same bits; `checkpoint_every`),
/// and so may `iterations` and `backend` here, after it. An edit of anything else is refused,
/// naming the keys: a run continues only with the settings it was trained with.
pub fn resume(dir: &Path, iterations: Option<usize>, backend: Option<Backend>) -> Result<(Run, FolderLock)> {
    let lock = lock_folder(dir)?;
    let run = resume_in(&lock, iterations, backend)?;
    Ok((run, lock))
}

/// [`resume`] from a run folder the caller has locked.
pub fn resume_in(folder: &FolderLock, iterations: Option<usize>, backend: Option<Backend>) -> Result<Run> {
    let dir = folder.path();
    let mut run = checkpoint::load(dir)?;
    let at = format!("{} (checkpoint at iteration {})", dir.display(), run.iteration);
    let trained = run.identity();
    let config_path = dir.join("config.toml");
    let mut config = run.config.clone();
    if config_path.is_file() {
        let on_disk = TrainConfig::load(&config_path)?;
        let edited = Identity::of(
            &on_disk,
            &run.map.hash(),
            run.start_table.as_ref().map(|t| t.text.as_str()),
        );
        let changed = changed_keys(&trained.settings, &edited.settings);
        if !changed.is_empty() {
            return Err(Error::invalid(
                config_path.display().to_string(),
                format!(
                    "edited since the checkpoint of {at}: {}; a run continues only with the settings it was trained with: undo the edit, or train a new run from it (`sef train --config {} --out NEW`)",
                    changed.join(", "),
                    config_path.display()
                ),
            ));
        }
        config.iterations = on_disk.iterations;
        config.backend = on_disk.backend;
        config.checkpoint_every = on_disk.checkpoint_every;
    }
    if let Some(record) = RunRecord::load(dir)?
        && record.id != trained.id
    {
        return Err(Error::invalid(
            dir.join(RUN_RECORD).display().to_string(),
            format!(
                "records run {} but the checkpoint of {at} is run {}: the folder holds files of different runs",
                record.id, trained.id
            ),
        ));
    }
    config.iterations = iterations.unwrap_or(config.iterations);
    config.backend = backend.unwrap_or(config.backend);
    if config.iterations < run.iteration {
        return Err(Error::invalid(
            "iterations",
            format!(
                "{} is fewer than the {} iterations {at} has completed",
                config.iterations, run.iteration
            ),
        ));
    }
    config.validate()?;
    if config.backend != run.config.backend {
        // The networks move to the new backend's device.
        run = checkpoint::load_with(dir, Some(config.backend))?;
    }
    run.config = config;
    Ok(run)
}

/// About how many bytes an iteration's episodes and the batches made from them can take at
/// most: every task's E episodes running to `max_steps`, each transition held as an episode
/// step (20 bytes), a training sample (24), its return and advantage (8) and, with sharing,
/// an entry of every task's policy batch (24 each, the most sharing can make) and Z's
/// samples (24).
fn episode_estimate(config: &TrainConfig, map: &Map) -> f64 {
    let n = map.n_tasks() as f64;
    let transitions = n * config.rollouts as f64 * config.max_steps as f64;
    let per_transition = match config.method {
        Method::Independent | Method::Compound => 52.0,
        Method::Oracle | Method::Z => 76.0 + 24.0 * n,
    };
    transitions * per_transition
}

/// Refuses runs too large for this machine's memory, before anything is allocated: the
/// networks ([`memory_estimate`]) and the episodes at their longest ([`episode_estimate`]).
fn check_memory(config: &TrainConfig, map: &Map) -> Result<()> {
    let nets = memory_estimate(
        map,
        config.method == Method::Compound,
        config.method == Method::Z,
        &config.hidden,
    );
    let episodes = episode_estimate(config, map);
    match total_memory() {
        Some(have) if nets + episodes > have => Err(Error::invalid(
            if nets > episodes {
                "config field `hidden`"
            } else {
                "config fields `max_steps` and `rollouts`"
            },
            format!(
                "on map {} the networks of hidden widths {:?} need about {:.1} GB to train and {} tasks × {} episodes of up to {} steps about {:.1} GB, more than this machine's {:.1} GB of memory",
                map.name,
                config.hidden,
                nets / 1e9,
                map.n_tasks(),
                config.rollouts,
                config.max_steps,
                episodes / 1e9,
                have / 1e9
            ),
        )),
        _ => Ok(()),
    }
}

/// This machine's memory in bytes (Linux's /proc/meminfo; None elsewhere).
fn total_memory() -> Option<f64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

/// The seeded generator of one stream.
pub fn stream(seed: u64, id: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(id);
    rng
}

impl Run {
    /// Loads the map named by the config and initialises the networks from the seed.
    pub fn new(config: TrainConfig) -> Result<Run> {
        let map = Map::load(&config.map)?;
        Run::on_map(config, map)
    }

    /// The same on a map already in memory (`sef bench --scale` generates its maps);
    /// `config.map` only names it. Validates the config first.
    pub fn on_map(config: TrainConfig, map: Map) -> Result<Run> {
        config.validate()?;
        let table = config.start_table(&map)?;
        Run::build(config, map, table, |config, map| {
            check_memory(config, map)?;
            Ok(Agent::new(
                map,
                config.method == Method::Compound,
                config.method == Method::Z,
                &config.agent_config(),
                &config.backend.device()?,
                &mut stream(config.seed, INIT_STREAM),
            ))
        })
    }

    /// A run at iteration 0 around given networks, with its start table (also the base a
    /// checkpoint loads into).
    pub fn with_agent(config: TrainConfig, map: Map, agent: Agent, start_table: Option<StartTable>) -> Result<Run> {
        Run::build(config, map, start_table, |_, _| Ok(agent))
    }

    /// A run at iteration 0: the world first ([`world_parts`]: its errors name the config's
    /// fields and cost no network), then the networks `agent` makes.
    fn build(
        config: TrainConfig,
        map: Map,
        start_table: Option<StartTable>,
        agent: impl FnOnce(&TrainConfig, &Map) -> Result<Agent>,
    ) -> Result<Run> {
        let fields = distance_fields(&map);
        let (oracle, starts) = world_parts(&config, &map, &fields, start_table.as_ref())?;
        let agent = agent(&config, &map)?;
        Ok(Run {
            actions: stream(config.seed, ACTION_STREAM),
            shares: stream(config.seed, SHARE_STREAM),
            config,
            map,
            fields,
            oracle,
            starts,
            start_table,
            agent,
            iteration: 0,
            env_steps: 0,
            curves: String::new(),
            zmaps: String::new(),
            resumable: true,
            layout: Layout::PerRow,
        })
    }

    /// What makes this run's results ([`Identity`]).
    pub fn identity(&self) -> Identity {
        Identity::of(
            &self.config,
            &self.map.hash(),
            self.start_table.as_ref().map(|t| t.text.as_str()),
        )
    }

    /// The run's `run.toml`.
    pub fn record(&self) -> RunRecord {
        RunRecord::new(
            &self.identity(),
            &self.map,
            self.start_table.as_ref().map(|t| t.text.as_str()),
            &self.config,
        )
    }

    pub fn done(&self) -> bool {
        self.iteration >= self.config.iterations
    }

    /// Runs the next iteration and appends its rows to the curves.
    pub fn step(&mut self) -> Result<IterationLog> {
        let it = self.iteration + 1;
        let world = World {
            map: &self.map,
            rules: self.config.rules(),
            fields: &self.fields,
            oracle: self.oracle.as_ref(),
            starts: &self.starts,
        };
        let streams = Streams {
            actions: &mut self.actions,
            shares: &mut self.shares,
        };
        let log = iterate(
            self.config.method,
            &mut self.agent,
            &world,
            &self.config.iteration_params(self.layout),
            it,
            streams,
        )?;
        self.iteration = it;
        self.env_steps += log.tasks.iter().map(|t| t.stats.steps as u64).sum::<u64>();
        for (k, t) in log.tasks.iter().enumerate() {
            let net = self.agent.net_of(k);
            let s = &t.stats;
            writeln!(
                self.curves,
                "{it},{},{k},{},{},{},{},{},{},{},{},{}",
                self.env_steps,
                s.redundant_steps,
                s.redundant_steps_code,
                s.mean_return,
                s.success_rate,
                t.policy_batch,
                t.shared_in,
                t.own_clipped,
                log.losses.policy[net],
                log.losses.value[net],
            )
            .expect("writing to a String");
        }
        if !log.z_share.is_empty() {
            for ((i, j), row) in pairs(self.map.n_tasks()).into_iter().zip(&log.z_share) {
                for (p, z) in self.map.cells.iter().zip(row) {
                    writeln!(self.zmaps, "{it},{i},{j},{},{},{z}", p.x, p.y).expect("writing to a String");
                }
            }
        }
        Ok(log)
    }

    /// The curves so far as CSV text.
    pub fn curves_csv(&self) -> String {
        format!("{CURVE_HEADER}\n{}", self.curves)
    }

    /// Z's share probabilities as CSV.
    pub fn zmaps_csv(&self) -> String {
        format!("{ZMAP_HEADER}\n{}", self.zmaps)
    }

    /// Writes curves, Z maps and a checkpoint to `out`, each atomically.
    pub fn save(&self, out: &Path) -> Result<()> {
        write_tables(out, self.tables())?;
        checkpoint::save(self, &out.join("checkpoint"))
    }

    /// The run's files as a save writes them beside its checkpoint: its config and identity
    /// (as of this checkpoint: a resume that trains further or elsewhere rewrites them here),
    /// its curves and Z maps.
    fn tables(&self) -> Vec<(&'static str, String)> {
        let mut tables = vec![
            ("config.toml", self.config.to_toml()),
            (RUN_RECORD, self.record().to_toml()),
            ("curves.csv", self.curves_csv()),
        ];
        if self.config.method == Method::Z {
            tables.push(("zmaps.csv", self.zmaps_csv()));
        }
        tables
    }

    /// Trains to the configured number of iterations, checkpointing into `out` every
    /// `checkpoint_every` iterations and at the end; `on_iteration` sees every iteration.
    /// The loop runs on a thread of the current rayon pool (the caller's own if it is one),
    /// so the iteration's serial parts and its parallel ones share the pool's threads:
    /// driven from outside the pool, every parallel part had to wake a sleeping worker and
    /// the run took about 4% longer (map 2, `z`, E = 24, 2 threads: 29,000 context
    /// switches against 12,500). The pool's other threads poll for work meanwhile
    /// ([`on_busy_pool`]): train one run per pool.
    pub fn train(&mut self, out: &Path, on_iteration: &mut (dyn FnMut(&Run, &IterationLog) + Send)) -> Result<()> {
        let folder = lock_folder(out)?;
        self.train_in(&folder, on_iteration)
    }

    /// [`Run::train`] into a folder the caller has locked (before loading the run from it,
    /// so no other process can train it meanwhile).
    pub fn train_in(
        &mut self,
        folder: &FolderLock,
        on_iteration: &mut (dyn FnMut(&Run, &IterationLog) + Send),
    ) -> Result<()> {
        on_busy_pool(|| self.train_here(folder.path(), on_iteration))
    }

    fn train_here(&mut self, out: &Path, on_iteration: &mut (dyn FnMut(&Run, &IterationLog) + Send)) -> Result<()> {
        if !self.resumable {
            return Err(Error::invalid(
                out.display().to_string(),
                "this is a model export without optimizer state: it evaluates but cannot resume training",
            ));
        }
        if self.iteration == 0 {
            // A fresh run's folder says what it is from the start; a resumed run's files
            // change with its next checkpoint, so they always describe one.
            write_tables(out, self.tables()[..2].to_vec())?;
        }
        let mut writer = Writer::default();
        let trained = self.train_loop(out, on_iteration, &mut writer);
        // The lock is held until the last save is on disk, whatever ended the loop.
        let saved = writer.finish();
        trained.and(saved)
    }

    fn train_loop(
        &mut self,
        out: &Path,
        on_iteration: &mut (dyn FnMut(&Run, &IterationLog) + Send),
        writer: &mut Writer,
    ) -> Result<()> {
        while !self.done() {
            let log = self.step()?;
            on_iteration(self, &log);
            if stop_requested() {
                writer.finish()?;
                self.save(out)?;
                let d = out.display();
                return Err(Error::Interrupted(format!(
                    "checkpoint written at iteration {} in {d}; continue with `sef train --resume {d}`",
                    self.iteration
                )));
            }
            if self.iteration.is_multiple_of(self.config.checkpoint_every) && !self.done() {
                writer.start(self, out)?;
            }
        }
        writer.finish()?;
        self.save(out)
    }

    /// [`Run::train`] with a progress bar (iteration, steps/s, mean redundant steps, ETA).
    pub fn train_with_progress(&mut self, folder: &FolderLock, show: bool) -> Result<()> {
        let bar = if show {
            ProgressBar::new(self.config.iterations as u64)
        } else {
            ProgressBar::hidden()
        };
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} it  {msg}  ETA {eta}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_prefix(format!("{} {}", self.config.method, self.map.name));
        bar.set_position(self.iteration as u64);
        let start = Instant::now();
        let steps_at_start = self.env_steps;
        let result = self.train_in(folder, &mut |run, log| {
            let redundant = log.tasks.iter().map(|t| t.stats.redundant_steps).sum::<f32>() / log.tasks.len() as f32;
            let rate = (run.env_steps - steps_at_start) as f64 / start.elapsed().as_secs_f64().max(1e-9);
            bar.set_message(format!("{rate:.0} steps/s  redundant {redundant:.2}"));
            bar.set_position(run.iteration as u64);
        });
        bar.finish_and_clear();
        result
    }
}
