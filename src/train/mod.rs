//! A training run: its state, one iteration's step with its rows of the curves, and the loop
//! that trains it with its checkpoints.

pub mod checkpoint;
mod folder;
mod memory;
mod overrides;
mod progress;
mod world;
mod writer;

use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::agent::Agent;
use crate::config::TrainConfig;
use crate::cpu::on_busy_pool;
use crate::curves::{self, CurveRow, Table, ZmapRow};
use crate::env::{DistanceField, Map, Oracle, StartSchedule, StartTable, distance_fields};
use crate::error::{Error, Result};
use crate::files::{FolderLock, lock_folder, shell_quoted};
use crate::iteration::{IterationLog, Streams, World, iterate};
use crate::losses::Layout;
use crate::method::Method;
use crate::provenance::{Identity, RUN_RECORD, RunRecord};
use crate::sharing::z::pairs;
use crate::stop::Stop;
pub use folder::{claim_fresh_folder, default_folder, fresh, resume, resume_in};
use memory::check_memory;
pub use overrides::Overrides;
pub use world::world_parts;
use writer::{Writer, write_tables};

/// Stream ids of the run's generators, all seeded from the run's seed.
const INIT_STREAM: u64 = 1;
const ACTION_STREAM: u64 = 2;
const SHARE_STREAM: u64 = 3;

/// Why a model export does not train further (said by [`Run::train`] and [`resume`]).
const NOT_RESUMABLE: &str = "is a model export without optimizer state: it evaluates but cannot resume training";

/// What a caller sees of every iteration of [`Run::train`].
pub type OnIteration<'a> = &'a mut (dyn FnMut(&Run, &IterationLog) + Send);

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
                config,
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
        let log = iterate(&mut self.agent, &world, &self.config, self.layout, it, streams)?;
        self.iteration = it;
        self.env_steps += log.tasks.iter().map(|t| t.stats.steps as u64).sum::<u64>();
        let curve_rows: Vec<CurveRow<f32>> = log
            .tasks
            .iter()
            .enumerate()
            .map(|(k, t)| {
                let (net, s) = (self.agent.net_of(k), &t.stats);
                CurveRow {
                    iteration: it,
                    env_steps: self.env_steps,
                    task: k,
                    redundant_steps: s.redundant_steps,
                    redundant_steps_code: s.redundant_steps_code,
                    mean_return: s.mean_return,
                    success_rate: s.success_rate,
                    policy_batch: t.policy_batch,
                    shared_in: t.shared_in,
                    own_clipped: t.own_clipped,
                    policy_loss: log.losses.policy[net],
                    value_loss: log.losses.value[net],
                }
            })
            .collect();
        curves::append(&mut self.curves, &curve_rows);
        let cells = &self.map.cells;
        let zmap_rows: Vec<ZmapRow> = pairs(self.map.n_tasks())
            .into_iter()
            .zip(&log.z_share)
            .flat_map(|((task_i, task_j), row)| {
                cells.iter().zip(row).map(move |(p, &z_share)| ZmapRow {
                    iteration: it,
                    task_i,
                    task_j,
                    x: p.x,
                    y: p.y,
                    z_share,
                })
            })
            .collect();
        curves::append(&mut self.zmaps, &zmap_rows);
        Ok(log)
    }

    /// The curves so far as CSV text.
    pub fn curves_csv(&self) -> String {
        curves::text::<CurveRow<f32>>(&self.curves)
    }

    /// Z's share probabilities as CSV.
    pub fn zmaps_csv(&self) -> String {
        curves::text::<ZmapRow>(&self.zmaps)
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
            (CurveRow::<f32>::FILE, self.curves_csv()),
        ];
        if self.config.method == Method::Z {
            tables.push((ZmapRow::FILE, self.zmaps_csv()));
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
    /// ([`on_busy_pool`]): train one run per pool. Once `stop` is tripped the run saves
    /// after its current iteration and returns [`Error::Interrupted`].
    pub fn train(&mut self, out: &Path, stop: &Stop, on_iteration: OnIteration) -> Result<()> {
        crate::kind::check_continuing(out, crate::kind::Kind::Run)?;
        crate::kind::mark(out, crate::kind::Kind::Run)?;
        let folder = lock_folder(out)?;
        self.train_in(&folder, stop, on_iteration)
    }

    /// [`Run::train`] into a folder the caller has locked (before loading the run from it,
    /// so no other process can train it meanwhile).
    pub fn train_in(&mut self, folder: &FolderLock, stop: &Stop, on_iteration: OnIteration) -> Result<()> {
        on_busy_pool(|| self.train_here(folder.path(), stop, on_iteration))
    }

    fn train_here(&mut self, out: &Path, stop: &Stop, on_iteration: OnIteration) -> Result<()> {
        if !self.resumable {
            return Err(Error::invalid(out.display().to_string(), NOT_RESUMABLE));
        }
        if self.iteration == 0 {
            // A fresh run's folder says what it is from the start; a resumed run's files
            // change with its next checkpoint, so they always describe one.
            write_tables(out, self.tables()[..2].to_vec())?;
        }
        let mut writer = Writer::default();
        let trained = self.train_loop(out, stop, on_iteration, &mut writer);
        // The lock is held until the last save is on disk, whatever ended the loop.
        let saved = writer.finish();
        trained.and(saved)
    }

    fn train_loop(&mut self, out: &Path, stop: &Stop, on_iteration: OnIteration, writer: &mut Writer) -> Result<()> {
        while !self.done() {
            let log = self.step()?;
            on_iteration(self, &log);
            if stop.requested() {
                writer.finish()?;
                self.save(out)?;
                return Err(Error::Interrupted(format!(
                    "checkpoint written at iteration {} in {}; continue with `sef train --resume {}`",
                    self.iteration,
                    out.display(),
                    shell_quoted(out)
                )));
            }
            if self.iteration.is_multiple_of(self.config.checkpoint_every) && !self.done() {
                writer.start(self, out)?;
            }
        }
        writer.finish()?;
        self.save(out)
    }
}
