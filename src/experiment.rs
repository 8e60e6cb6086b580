//! Experiments: a grid of methods × rollouts × variants × seeds on one map, each cell a
//! training run in its own folder, run `jobs` at a time, complete cells skipped, partial ones
//! resumed from their checkpoint, shardable over a cluster. Variants are named sets of
//! train-config overrides (ablations: `[variants.zc01] z_c = 0.1`).

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::config::TrainConfig;
use crate::env::{Map, distance_fields};
use crate::error::{Error, Result, read_input, read_text};
use crate::files::{create_dir, lock_file, lock_folder, normalize, relative_to, write_atomic};
use crate::iteration::Method;
use crate::provenance::{EXPERIMENT_RECORD, ExperimentRecord, Identity, changed_keys};
use crate::report::reference::Reference;
use crate::report::{ReportOptions, ZmapScale, find_runs, write_report};
use crate::runs::{run_name, valid_variant_name};
use crate::train::Run;
use crate::train::checkpoint;

/// The built-in default: the paper's environment 1 experiment.
pub const DEFAULT_CONFIG: &str = include_str!("../configs/paper/env1-gated.toml");
/// Where the built-in default's relative paths resolve: the configs of the source tree the
/// binary was built from, so `sef experiment` runs from any folder.
pub const DEFAULT_BASE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/paper");

/// What the report of an experiment shows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReportConfig {
    /// Redundant steps counted as "solved" for the steps-to-threshold column.
    pub threshold: f64,
    /// The task pairs of the Z maps: `[0, 1]` (what the paper shows for environments 1
    /// and 2) or a list, `[[0, 1], [1, 2]]` (Fig. 6).
    pub pair: Pairs,
    /// The E of the run (its lowest seed) the Z maps show; the smallest E if unset.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub zmap_rollouts: Option<usize>,
    /// The Z maps' colours: on the fixed scale [0, 1], auto-scaled per panel as the authors'
    /// plots are (so they cannot show whether Z passed Z_c), or both.
    pub zmap_scale: ZmapScale,
    /// Reference runs to compare the returns with (a CSV relative to the experiment file,
    /// [`crate::report::reference`]), e.g. the authors' logged runs of environment 2.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference: Option<PathBuf>,
    /// What the report calls them ("the reference runs" if unset).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_label: Option<String>,
}

impl Default for ReportConfig {
    fn default() -> Self {
        ReportConfig {
            threshold: 5.0,
            pair: Pairs(vec![(0, 1)]),
            zmap_rollouts: None,
            zmap_scale: ZmapScale::Fixed,
            reference: None,
            reference_label: None,
        }
    }
}

impl ReportConfig {
    /// The reference runs, read, if the config names them.
    fn load_reference(&self) -> Result<Option<Reference>> {
        self.reference
            .as_deref()
            .map(|p| Reference::load(p, self.reference_label.as_deref().unwrap_or("the reference runs")))
            .transpose()
    }
}

/// Task pairs, written as one `[i, j]` or a list of them.
#[derive(Clone, Debug, PartialEq)]
pub struct Pairs(pub Vec<(usize, usize)>);

#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum PairsForm {
    One((usize, usize)),
    Many(Vec<(usize, usize)>),
}

impl Serialize for Pairs {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self.0.as_slice() {
            [one] => PairsForm::One(*one),
            many => PairsForm::Many(many.to_vec()),
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for Pairs {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        Ok(Pairs(match PairsForm::deserialize(d)? {
            PairsForm::One(p) => vec![p],
            PairsForm::Many(ps) => ps,
        }))
    }
}

/// An experiment file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// The map file, relative to the experiment file.
    pub map: PathBuf,
    pub methods: Vec<Method>,
    /// Episodes per task per iteration, one cell column per value.
    pub rollouts: Vec<usize>,
    pub seeds: Vec<u64>,
    pub iterations: usize,
    /// A train config file (relative to the experiment file) whose keys apply to every run
    /// before `[train]`'s: a profile such as `configs/profiles/authors-code.toml`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<PathBuf>,
    /// Overrides of any training hyper-parameter (the keys of a train config).
    #[serde(default)]
    pub train: toml::Table,
    /// Named sets of further overrides, each a grid axis value: every method × rollouts ×
    /// seed runs once per variant (after `[train]`). None: one run per cell, as before.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub variants: BTreeMap<String, toml::Table>,
    #[serde(default)]
    pub report: ReportConfig,
}

/// Whether no value of `xs` appears twice.
fn distinct<T: PartialEq>(xs: &[T]) -> bool {
    xs.iter().enumerate().all(|(i, x)| !xs[..i].contains(x))
}

/// One run of the grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    pub method: Method,
    pub rollouts: usize,
    /// The variant's name, if the experiment has variants.
    pub variant: Option<String>,
    pub seed: u64,
}

impl Cell {
    /// The run's folder name: `<method>-e<E>-s<seed>`, or `<method>-<variant>-e<E>-s<seed>`.
    pub fn name(&self) -> String {
        run_name(self.method, self.variant.as_deref(), self.rollouts, self.seed)
    }
}

/// Keys the grid sets, so neither `[train]` nor a variant may.
const GRID_KEYS: [&str; 5] = ["map", "method", "rollouts", "seed", "iterations"];

impl ExperimentConfig {
    pub fn load(path: &Path) -> Result<Self> {
        let base = path.parent().unwrap_or(Path::new("."));
        Self::parse(&read_input(path)?, &path.display().to_string(), base)
    }

    /// The built-in paper environment 1 experiment.
    pub fn builtin() -> Self {
        Self::parse(DEFAULT_CONFIG, "built-in env1-gated", Path::new(DEFAULT_BASE))
            .expect("the built-in config is valid")
    }

    /// Parses and validates; the map path is resolved against `base`.
    pub fn parse(text: &str, origin: &str, base: &Path) -> Result<Self> {
        let mut cfg: ExperimentConfig =
            toml::from_str(text).map_err(|e| Error::toml(origin, "bad experiment config", text, &e))?;
        // The map and profiles are named relative to the experiment file, kept relative to here.
        cfg.rebase_paths(origin, |p| normalize(&base.join(p)))?;
        let field =
            |name: &str, ok: bool, expected: &str| Error::require(ok, format!("{origin}: field `{name}`"), expected);
        field("methods", !cfg.methods.is_empty(), "at least one method")?;
        field("rollouts", !cfg.rollouts.is_empty(), "at least one value")?;
        field("seeds", !cfg.seeds.is_empty(), "at least one seed")?;
        // Two cells with one name would share one run folder.
        field(
            "methods",
            distinct(&cfg.methods),
            &format!("no value twice, got {:?}", cfg.methods),
        )?;
        field(
            "rollouts",
            distinct(&cfg.rollouts),
            &format!("no value twice, got {:?}", cfg.rollouts),
        )?;
        field(
            "seeds",
            distinct(&cfg.seeds),
            &format!("no value twice, got {:?}", cfg.seeds),
        )?;
        for name in cfg.variants.keys() {
            field(
                &format!("variants.{name}"),
                valid_variant_name(name),
                "a variant name of 1-40 ASCII letters, digits, `_` or `-` (it names run folders)",
            )?;
        }
        // Everything a cell's run checks, checked for every cell kind before any folder is
        // made or any run trains: the map and start table load, every config is valid, the
        // oracle has regions to read, the table has starts enough, Z has two tasks.
        let map = Map::load(&cfg.map)?;
        let fields = distance_fields(&map);
        for &rollouts in &cfg.rollouts {
            for variant in cfg.variant_names() {
                for &method in &cfg.methods {
                    let cell = Cell {
                        method,
                        rollouts,
                        variant: variant.clone(),
                        seed: cfg.seeds[0],
                    };
                    let train = cfg.train_config(&cell, origin)?;
                    let at = |e: Error| Error::invalid(format!("{origin}: run {}", cell.name()), e.to_string());
                    train.validate().map_err(at)?;
                    let table = train.start_table(&map).map_err(at)?;
                    crate::train::world_parts(&train, &map, &fields, table.as_ref()).map_err(at)?;
                }
            }
        }
        // A reference that does not read, or that has no run of the grid, would only show
        // in the report, after every run trained.
        if let Some(reference) = cfg.report.load_reference()? {
            let grid: BTreeSet<(Method, usize)> = cfg
                .methods
                .iter()
                .flat_map(|&m| cfg.rollouts.iter().map(move |&e| (m, e)))
                .collect();
            let held: Vec<String> = reference.runs.keys().map(|(m, e)| format!("{m} at E = {e}")).collect();
            field(
                "report.reference",
                reference.runs.keys().any(|k| grid.contains(k)),
                &format!(
                    "a file with a run of one of the grid's methods × E at least; {} holds {}",
                    reference.path.display(),
                    held.join(", ")
                ),
            )?;
        }
        if let Some(label) = &cfg.report.reference_label {
            field(
                "report.reference_label",
                cfg.report.reference.is_some(),
                "`reference` too: the label names the reference runs",
            )?;
            field(
                "report.reference_label",
                !label.trim().is_empty() && !label.contains('\n'),
                "a one-line, non-empty name",
            )?;
        }
        if cfg.methods.contains(&Method::Z) {
            for &(i, j) in &cfg.report.pair.0 {
                field(
                    "report.pair",
                    i < j && j < map.n_tasks(),
                    &format!(
                        "two tasks i < j of map {} (0..{}) for the Z maps, got [{i}, {j}]",
                        map.name,
                        map.n_tasks()
                    ),
                )?;
            }
            if let Some(e) = cfg.report.zmap_rollouts {
                field(
                    "report.zmap_rollouts",
                    cfg.rollouts.contains(&e),
                    &format!("one of the grid's rollouts {:?}, got {e}", cfg.rollouts),
                )?;
            }
        }
        Ok(cfg)
    }

    /// Every path the config names (the map, the profiles, a variant's too) as `rebase` gives
    /// it; a variant's `profile` must be a path.
    fn rebase_paths(&mut self, origin: &str, rebase: impl Fn(&Path) -> PathBuf) -> Result<()> {
        self.map = rebase(&self.map);
        self.profile = self.profile.as_deref().map(&rebase);
        self.report.reference = self.report.reference.as_deref().map(&rebase);
        for (name, table) in self.variants.iter_mut() {
            if let Some(v) = table.get_mut(PROFILE) {
                let path = v.as_str().ok_or_else(|| {
                    Error::invalid(
                        format!("{origin}: [variants.{name}].{PROFILE}"),
                        "expected the path of a train config file",
                    )
                })?;
                *v = rebase(Path::new(path)).display().to_string().into();
            }
        }
        Ok(())
    }

    /// The variants' names (by name), or one `None` without variants.
    fn variant_names(&self) -> Vec<Option<String>> {
        if self.variants.is_empty() {
            vec![None]
        } else {
            self.variants.keys().cloned().map(Some).collect()
        }
    }

    /// The grid, in a fixed order: rollouts, then variant, then method, then seed.
    pub fn cells(&self) -> Vec<Cell> {
        let mut out = Vec::new();
        for &rollouts in &self.rollouts {
            for variant in self.variant_names() {
                for &method in &self.methods {
                    for &seed in &self.seeds {
                        out.push(Cell {
                            method,
                            rollouts,
                            variant: variant.clone(),
                            seed,
                        });
                    }
                }
            }
        }
        out
    }

    /// The training config of one cell: defaults, then the experiment's profile, `[train]`,
    /// the variant's profile and the variant's own keys, then the cell's values.
    pub fn train_config(&self, cell: &Cell, origin: &str) -> Result<TrainConfig> {
        let mut sections = Vec::new();
        if let Some(p) = &self.profile {
            sections.push((format!("profile {}", p.display()), profile(p)?));
        }
        sections.push(("[train]".to_string(), self.train.clone()));
        if let Some(v) = &cell.variant {
            let overrides = self.variants.get(v).ok_or_else(|| {
                Error::invalid(format!("{origin}: variant `{v}`"), "a variant of the experiment file")
            })?;
            let mut own = overrides.clone();
            if let Some(p) = own.remove(PROFILE) {
                let p = PathBuf::from(p.as_str().unwrap_or_default());
                sections.push((format!("profile {} of [variants.{v}]", p.display()), profile(&p)?));
            }
            sections.push((format!("[variants.{v}]"), own));
        }
        let mut table = toml::Table::try_from(TrainConfig::default()).expect("configs serialize");
        let mut cfg = TrainConfig::default();
        for (section, overrides) in sections {
            for (k, v) in overrides {
                if GRID_KEYS.contains(&k.as_str()) {
                    return Err(Error::invalid(
                        format!("{origin}: {section}.{k}"),
                        format!("set by the experiment's grid; remove it from {section}"),
                    ));
                }
                table.insert(k, v);
            }
            // Read after each section, so an error names the section it comes from.
            cfg = table.clone().try_into().map_err(|e: toml::de::Error| {
                Error::toml(&format!("{origin}: {section}"), "bad training override", "", &e)
            })?;
        }
        cfg.map = self.map.clone();
        cfg.method = cell.method;
        cfg.rollouts = cell.rollouts;
        cfg.seed = cell.seed;
        cfg.iterations = self.iterations;
        Ok(cfg)
    }
}

/// The key of a variant that names a profile.
const PROFILE: &str = "profile";

/// The keys of train config file `path` (a profile), checked as a train config.
fn profile(path: &Path) -> Result<toml::Table> {
    let text = read_input(path)?;
    let origin = path.display().to_string();
    TrainConfig::parse(&text, &origin)?;
    toml::from_str(&text).map_err(|e| Error::toml(&origin, "bad config", &text, &e))
}

/// Parses a seed list: ranges and single seeds separated by commas (`1-10`, `1,2,5`,
/// `1-3,7`), each seed once.
pub fn parse_seeds(text: &str) -> std::result::Result<Vec<u64>, String> {
    let bad = |why: &str| format!("expected seeds like 1-10 or 1,2,5 ({why}), got {text:?}");
    let mut seeds = Vec::new();
    for part in text.split(',') {
        let number = |s: &str| s.trim().parse::<u64>().map_err(|_| bad("whole numbers"));
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (number(a)?, number(b)?);
                if a > b || b - a >= 10_000 {
                    return Err(bad("a range from low to high, at most 10000 seeds"));
                }
                seeds.extend(a..=b);
            }
            None => seeds.push(number(part)?),
        }
    }
    if !distinct(&seeds) {
        return Err(bad("each seed once"));
    }
    // Seeds are written to TOML files, whose integers are i64.
    if seeds.iter().any(|&s| s > i64::MAX as u64) {
        return Err(bad("at most 9223372036854775807"));
    }
    Ok(seeds)
}

/// A seed list from the command line (`--seeds 1-10`), parsed by [`parse_seeds`].
#[derive(Clone, Debug, PartialEq)]
pub struct Seeds(pub Vec<u64>);

impl std::str::FromStr for Seeds {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        parse_seeds(s).map(Seeds)
    }
}

/// Which part of the grid this process runs: shard `index` of `count` (0-based), cells
/// assigned round-robin by their position in the grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let bad = || format!("expected I/N with 0 <= I < N (e.g. 0/4), got {s:?}");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl Shard {
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    pub fn select(&self, cells: Vec<Cell>) -> Vec<Cell> {
        cells
            .into_iter()
            .enumerate()
            .filter(|(i, _)| i % self.count == self.index)
            .map(|(_, c)| c)
            .collect()
    }
}

/// Iterations a cell's folder has completed according to its checkpoint (0 if none).
pub fn completed(dir: &Path) -> usize {
    checkpoint::resolve(dir)
        .ok()
        .and_then(|c| checkpoint::completed_iterations(&c))
        .unwrap_or(0)
}

/// How `threads` split between at most `jobs` jobs for `runs` runs: (jobs, threads per job).
/// Each job trains its runs on a pool of its own, jobs × threads per job ≤ threads (one pool
/// shared between jobs made the default experiment 1.65x slower). No more jobs than runs:
/// a grid smaller than the machine gives each run more threads.
pub fn job_split(threads: usize, jobs: usize, runs: usize) -> (usize, usize) {
    let jobs = jobs.min(runs).max(1);
    (jobs, (threads / jobs).max(1))
}

/// The record of what `cfg`'s grid holds ([`ExperimentRecord`]): every cell's identity.
pub fn record(cfg: &ExperimentConfig) -> Result<ExperimentRecord> {
    let map = Map::load(&cfg.map)?;
    let mut record = ExperimentRecord {
        name: cfg.name.clone(),
        map_name: map.name.clone(),
        map_hash: map.hash(),
        iterations: cfg.iterations,
        variants: !cfg.variants.is_empty(),
        settings: BTreeMap::new(),
        cells: BTreeMap::new(),
        grid: cfg.cells().iter().map(Cell::name).collect(),
    };
    // A variant's cells share one start table (its `starts`); read it once.
    let mut tables = BTreeMap::new();
    for cell in cfg.cells() {
        let train = cfg.train_config(&cell, &cfg.name)?;
        let variant = cell.variant.clone().unwrap_or_default();
        if !tables.contains_key(&variant) {
            tables.insert(variant.clone(), train.start_table(&map)?.map(|t| t.text));
        }
        let identity = Identity::of(&train, &map.hash(), tables[&variant].as_deref());
        record.insert(cell.name(), &variant, &train, &identity);
    }
    Ok(record)
}

/// Binds folder `out` to `cfg`, before any run trains: the first experiment into a folder
/// records what it holds (`cells.toml`, `experiment.toml`); a later one must be the same
/// experiment (name, map by content, variants or not), give every cell it shares with the
/// folder the same settings, and train no fewer iterations. It may add cells (seeds, E,
/// methods, variants) and raise the iterations; both records then describe the union.
/// Several processes may bind at once (shards of one array): the check and the write are one
/// step under a lock, so the first writer wins and the others check against it.
pub fn bind(cfg: &ExperimentConfig, out: &Path) -> Result<()> {
    if out.join("config.toml").is_file() || out.join("meta.json").is_file() {
        return Err(Error::invalid(
            out.display().to_string(),
            "holds a run (or a checkpoint), not an experiment; an experiment writes into a folder of its own: choose another --out",
        ));
    }
    create_dir(out)?;
    let new = record(cfg)?;
    let _lock = lock_file(&out.join(CELLS_LOCK))?;
    let old = match ExperimentRecord::load(out)? {
        Some(old) => Some(old),
        None => legacy_record(out, &new)?,
    };
    let exp_path = out.join("experiment.toml");
    let folder = out.display();
    let Some(mut merged) = old else {
        write_atomic(&exp_path, held_text(cfg, out).as_bytes())?;
        return write_atomic(&out.join(EXPERIMENT_RECORD), new.to_toml().as_bytes());
    };
    let refuse = |what: String| {
        Error::invalid(
            folder.to_string(),
            format!(
                "{what}; use another --out for this experiment, or add --force to move the folder aside to {folder}.old-K and start afresh"
            ),
        )
    };
    if merged.name != new.name || merged.map_hash != new.map_hash || merged.variants != new.variants {
        let variants = |v: bool| if v { "with variants" } else { "without variants" };
        return Err(refuse(format!(
            "holds experiment `{}` on map {} (hash {}, {}), not `{}` on map {} (hash {}, {})",
            merged.name,
            merged.map_name,
            merged.map_hash,
            variants(merged.variants),
            new.name,
            new.map_name,
            new.map_hash,
            variants(new.variants)
        )));
    }
    // The settings every cell of a variant shares, whether or not the cells overlap: new
    // cells with other settings would make the folder hold a mix.
    for (variant, settings) in &new.settings {
        if let Some(held) = merged.settings.get(variant).filter(|held| *held != settings) {
            let of = if variant.is_empty() {
                String::new()
            } else {
                format!(" of variant {variant}")
            };
            return Err(refuse(format!(
                "holds runs{of} with other settings: {}",
                changed_keys(held, settings).join(", ")
            )));
        }
    }
    // Each distinct change once, with the cells it touches.
    let mut changes: BTreeMap<Vec<String>, Vec<String>> = BTreeMap::new();
    for (name, cell) in &new.cells {
        if merged.cells.get(name).is_some_and(|was| was.id != cell.id) {
            let keys = changed_keys(
                &merged.cell_settings(name).unwrap_or_default(),
                &new.cell_settings(name).unwrap_or_default(),
            );
            changes.entry(keys).or_default().push(name.clone());
        }
    }
    if !changes.is_empty() {
        let list: Vec<String> = changes
            .iter()
            .map(|(keys, cells)| {
                format!(
                    "{} ({} runs, e.g. {})",
                    if keys.is_empty() {
                        "settings".to_string()
                    } else {
                        keys.join(", ")
                    },
                    cells.len(),
                    cells[0]
                )
            })
            .collect();
        return Err(refuse(format!(
            "holds runs of this experiment with other settings: {}",
            list.join("; ")
        )));
    }
    if new.iterations < merged.iterations {
        return Err(refuse(format!(
            "iterations: {} -> {}: its runs are trained to {}, and a folder never holds shorter ones",
            merged.iterations, new.iterations, merged.iterations
        )));
    }
    // The union: the folder's cells and the new ones, trained to the new count.
    let before = merged.clone();
    merged.iterations = new.iterations;
    merged.settings.extend(new.settings);
    merged.cells.extend(new.cells);
    let held = read_held(&exp_path)?;
    let union = match &held {
        Some(held) => union(held, cfg),
        None => cfg.clone(),
    };
    merged.grid = union.cells().iter().map(Cell::name).collect();
    if merged != before || held.as_ref() != Some(&union) {
        write_atomic(&exp_path, held_text(&union, out).as_bytes())?;
        write_atomic(&out.join(EXPERIMENT_RECORD), merged.to_toml().as_bytes())?;
    }
    Ok(())
}

/// The lock file under which an experiment folder's records are read and written.
const CELLS_LOCK: &str = ".sef.cells.lock";

/// `cfg` as the folder `out` records it (`experiment.toml`): its map and profile relative
/// to `out`, as an experiment file's paths are read, so `sef experiment OUT/experiment.toml`
/// reruns it from any working folder.
fn held_text(cfg: &ExperimentConfig, out: &Path) -> String {
    let mut held = cfg.clone();
    held.rebase_paths(&cfg.name, |p| relative_to(p, out))
        .expect("a parsed config's profiles are paths");
    toml::to_string(&held).expect("configs serialize")
}

/// Moves experiment folder `out` aside (`--force`) unless another process works in it: its
/// records' lock and every cell's are taken first, and held while it moves.
pub fn move_aside(out: &Path) -> Result<PathBuf> {
    let _records = lock_file(&out.join(CELLS_LOCK))?;
    let mut cells = Vec::new();
    for entry in std::fs::read_dir(out).map_err(|e| Error::io(out, e))?.flatten() {
        if entry.path().join(".sef.lock").is_file() {
            cells.push(lock_folder(&entry.path())?);
        }
    }
    crate::files::move_aside(out)
}

/// The experiment config a folder holds (`experiment.toml`), if any, as written.
fn read_held(path: &Path) -> Result<Option<ExperimentConfig>> {
    if !path.is_file() {
        return Ok(None);
    }
    let text = read_text(path)?;
    let mut held: ExperimentConfig = toml::from_str(&text)
        .map_err(|e| Error::toml(&path.display().to_string(), "bad experiment record", &text, &e))?;
    // Its paths are relative to its folder; compared with a fresh config's, from here.
    let base = path.parent().unwrap_or(Path::new("."));
    held.rebase_paths(&path.display().to_string(), |p| normalize(&base.join(p)))?;
    Ok(Some(held))
}

/// `held`'s grid with `new`'s values added (in `held`'s order, then `new`'s), and `new`'s
/// other fields: the experiment a folder holds after `new` ran into it.
fn union(held: &ExperimentConfig, new: &ExperimentConfig) -> ExperimentConfig {
    fn add<T: Clone + PartialEq>(a: &[T], b: &[T]) -> Vec<T> {
        let mut out = a.to_vec();
        out.extend(b.iter().filter(|x| !a.contains(x)).cloned());
        out
    }
    let mut u = new.clone();
    u.methods = add(&held.methods, &new.methods);
    u.rollouts = add(&held.rollouts, &new.rollouts);
    u.seeds = add(&held.seeds, &new.seeds);
    u.variants = held.variants.clone();
    u.variants.extend(new.variants.clone());
    u
}

/// The record of an experiment folder from before `cells.toml`: its `experiment.toml`'s
/// name, and each of `new`'s cells whose run folder exists, read from its files.
fn legacy_record(out: &Path, new: &ExperimentRecord) -> Result<Option<ExperimentRecord>> {
    let held = read_held(&out.join("experiment.toml"))?;
    let mut record = ExperimentRecord {
        name: held.as_ref().map_or(new.name.clone(), |h| h.name.clone()),
        cells: BTreeMap::new(),
        settings: BTreeMap::new(),
        iterations: 0,
        ..new.clone()
    };
    for (name, cell) in &new.cells {
        let dir = out.join(name);
        if !dir.join("config.toml").is_file() {
            continue;
        }
        let run = crate::provenance::of_folder(&dir)?;
        if run.record.map_hash != new.map_hash {
            record.map_hash = run.record.map_hash.clone();
            record.map_name = run.record.map_name.clone();
        }
        record.insert(name.clone(), &cell.settings, &run.config, &run.identity);
        record.iterations = record.iterations.max(completed(&dir));
    }
    Ok((held.is_some() || !record.cells.is_empty()).then_some(record))
}

/// What [`run`] did: the cells it trained.
#[derive(Debug, Default)]
pub struct Ran {
    pub done: Vec<String>,
}

/// Binds `out` to the experiment ([`bind`]), then runs every pending cell of the shard with
/// up to `jobs` worker threads ([`job_split`]), each cell in its run folder under that
/// folder's lock: shards of one grid train side by side into one folder, and a cell another
/// process is training is left to it ([`Error::Busy`] once the others are done). After a
/// Ctrl-C no further cell starts.
pub fn run(cfg: &ExperimentConfig, out: &Path, jobs: usize, shard: Shard, progress: bool) -> Result<Ran> {
    bind(cfg, out)?;
    let cells = shard.select(cfg.cells());
    let pending: Vec<Cell> = cells
        .into_iter()
        .filter(|c| completed(&out.join(c.name())) < cfg.iterations)
        .collect();
    let total: u64 = pending
        .iter()
        .map(|c| (cfg.iterations - completed(&out.join(c.name()))) as u64)
        .sum();
    let bar = if progress {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} it  {per_sec}  {msg}  ETA {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix(cfg.name.clone());
    let n_pending = pending.len();
    let queue = Mutex::new(VecDeque::from(pending));
    let done = Mutex::new(Vec::new());
    let busy = Mutex::new(Vec::new());
    let failures = Mutex::new(Vec::new());
    let (jobs, per_job) = job_split(rayon::current_num_threads(), jobs, n_pending);
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| {
                let pool = match rayon::ThreadPoolBuilder::new().num_threads(per_job).build() {
                    Ok(pool) => pool,
                    Err(e) => {
                        failures.lock().expect("failures").push(format!("a job's threads: {e}"));
                        return;
                    }
                };
                pool.install(|| {
                    loop {
                        if crate::train::stop_requested() {
                            break;
                        }
                        let Some(cell) = queue.lock().expect("queue").pop_front() else {
                            break;
                        };
                        let dir = out.join(cell.name());
                        match run_cell(cfg, &cell, &dir, &bar) {
                            Err(Error::Busy(_)) => busy.lock().expect("busy").push(cell.name()),
                            Ok(()) => {
                                let mut d = done.lock().expect("done");
                                d.push(cell.name());
                                bar.set_message(format!("{}/{n_pending} runs done", d.len()));
                            }
                            Err(e) => failures.lock().expect("failures").push(format!("{}: {e}", cell.name())),
                        }
                    }
                });
            });
        }
    });
    bar.finish_and_clear();
    let failures = failures.into_inner().expect("failures");
    if crate::train::stop_requested() {
        return Err(Error::Interrupted(format!(
            "unfinished runs in {} keep their checkpoints; run the same `sef experiment` command again to continue",
            out.display()
        )));
    }
    if !failures.is_empty() {
        return Err(Error::invalid(
            out.display().to_string(),
            format!("{} runs failed:\n  {}", failures.len(), failures.join("\n  ")),
        ));
    }
    let busy = busy.into_inner().expect("busy");
    if !busy.is_empty() {
        return Err(Error::Busy(format!(
            "{}: {} runs were being trained by another sef process and were left to it ({}); run the same command again once it has finished",
            out.display(),
            busy.len(),
            busy.join(", ")
        )));
    }
    Ok(Ran {
        done: done.into_inner().expect("done"),
    })
}

/// Runs (or resumes, to the experiment's iterations) one cell to completion in `dir`, which
/// it locks first ([`Error::Busy`] if another process holds it). A run there must be the
/// cell's own: one retrained by hand with other settings is refused, naming the keys.
fn run_cell(cfg: &ExperimentConfig, cell: &Cell, dir: &Path, bar: &ProgressBar) -> Result<()> {
    let folder = lock_folder(dir)?;
    let config = cfg.train_config(cell, &cfg.name)?;
    let mut run = if checkpoint::resolve(dir).is_ok() {
        let run = crate::train::resume_in(&folder, Some(cfg.iterations), None)?;
        let want = Identity::of(
            &config,
            &run.map.hash(),
            run.start_table.as_ref().map(|t| t.text.as_str()),
        );
        let changed = changed_keys(&want.settings, &run.identity().settings);
        if !changed.is_empty() {
            return Err(Error::invalid(
                dir.display().to_string(),
                format!(
                    "holds a run with other settings than its cell's: {}",
                    changed.join(", ")
                ),
            ));
        }
        run
    } else {
        Run::new(config)?
    };
    run.train_in(&folder, &mut |_run, _log| bar.inc(1))
}

/// A report written: its files (in `out`) and its warnings (also at the top of report.md).
#[derive(Debug)]
pub struct Report {
    pub files: Vec<String>,
    pub warnings: Vec<String>,
}

/// The report of an experiment folder (and any more folders, e.g. other shards').
pub fn report(dirs: &[PathBuf], out: &Path) -> Result<Report> {
    let mut found = find_runs(dirs)?;
    let exp = dirs.iter().map(|d| d.join("experiment.toml")).find(|p| p.is_file());
    let (title, config_text, report_cfg) = match &exp {
        Some(p) => {
            // Read as the folder holds it: paths relative to the folder.
            let cfg = read_held(p)?.expect("the file is there");
            (cfg.name.clone(), Some(read_text(p)?), cfg.report)
        }
        None => (
            format!("sef runs in {}", dirs[0].display()),
            None,
            ReportConfig::default(),
        ),
    };
    let mut settings_text = None;
    for d in dirs {
        if let Some(record) = ExperimentRecord::load(d)? {
            found.warnings.extend(held_disagrees(d, &record));
            settings_text.get_or_insert_with(|| toml::to_string(&record.settings).expect("records serialize"));
        }
    }
    // A folder moved, or its reference file gone: the report without the comparison.
    let reference = report_cfg.load_reference().unwrap_or_else(|e| {
        found.warnings.push(format!(
            "the reference runs that experiment.toml names ([report] reference) were not read, so the report does not compare with them: {e}"
        ));
        None
    });
    let opts = ReportOptions {
        threshold: report_cfg.threshold,
        pairs: report_cfg.pair.0,
        zmap_rollouts: report_cfg.zmap_rollouts,
        zmap_scale: report_cfg.zmap_scale,
        title,
        config_text,
        settings_text,
        warnings: found.warnings.clone(),
        reference,
    };
    Ok(Report {
        files: write_report(&found.runs, out, &opts)?,
        warnings: found.warnings,
    })
}

/// Where folder `dir`'s `experiment.toml` does not describe what its record says the runs
/// are (edited by hand): its name, iterations, grid or any variant's resolved settings.
fn held_disagrees(dir: &Path, record: &ExperimentRecord) -> Vec<String> {
    let path = dir.join("experiment.toml");
    let held = match read_held(&path) {
        Ok(Some(held)) => held,
        Ok(None) => return Vec::new(),
        Err(e) => return vec![format!("{e}")],
    };
    let mut differ = Vec::new();
    if held.name != record.name {
        differ.push(format!("name: {} -> {}", record.name, held.name));
    }
    if held.iterations != record.iterations {
        differ.push(format!("iterations: {} -> {}", record.iterations, held.iterations));
    }
    let grid: Vec<String> = held.cells().iter().map(Cell::name).collect();
    if grid != record.grid {
        differ.push("the grid".to_string());
    }
    for variant in held.variant_names() {
        let key = variant.clone().unwrap_or_default();
        let Some(recorded) = record.settings.get(&key) else {
            continue;
        };
        let cell = Cell {
            variant,
            ..held.cells()[0].clone()
        };
        let Ok(config) = held.train_config(&cell, &path.display().to_string()) else {
            differ.push(format!("the settings of variant `{key}` (they no longer resolve)"));
            continue;
        };
        let table_hash = recorded.get("start_table").and_then(|v| v.as_str());
        let mut settings = Identity::with_table_hash(&config, &record.map_hash, table_hash).settings;
        for k in crate::provenance::CELL_KEYS {
            settings.remove(k);
        }
        differ.extend(changed_keys(recorded, &settings));
    }
    if differ.is_empty() {
        return Vec::new();
    }
    vec![format!(
        "{} does not describe the runs its cells.toml records ({}): edited by hand? report.md quotes both; the runs' settings are those of cells.toml",
        path.display(),
        differ.join(", ")
    )]
}
