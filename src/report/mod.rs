//! Reports over finished runs: learning curves in the paper's layout with bootstrap bands,
//! the summary table, Z sharing-confidence maps and Z's agreement with the oracle, and
//! `report.md`. Reports read run folders (curves, configs, checkpoints); they never reach
//! into training.

pub mod figures;
pub mod reference;
pub mod stats;

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::config::TrainConfig;
use crate::env::{Map, Oracle, OracleSource, distance_fields};
use crate::error::{Error, Result, read_text};
use crate::files::{Staged, create_dir, write_atomic};
use crate::iteration::Method;
use crate::plot::PALETTE;
use crate::provenance::{self, ExperimentRecord, FolderRun, Identity, RunRecord, changed_keys};
use crate::runs::variant_of;
use crate::train::stop_point;
use stats::{Estimate, bootstrap, iqm, mean, moving_average};

/// The curves of one finished (or partial) run.
#[derive(Clone, Debug)]
pub struct RunData {
    pub dir: PathBuf,
    pub config: TrainConfig,
    /// What made it: its identity and its map by content ([`crate::provenance`]).
    pub record: RunRecord,
    pub identity: Identity,
    /// The experiment variant the run belongs to, read from its folder name
    /// (`<method>-<variant>-e<E>-s<seed>`); None for runs of experiments without variants.
    pub variant: Option<String>,
    /// Cumulative env steps at each iteration (index = iteration - 1).
    pub env_steps: Vec<f64>,
    /// `redundant[task][iteration - 1]`, our definition.
    pub redundant: Vec<Vec<f64>>,
    /// `returns[task][iteration - 1]`: the undiscounted episode return, mean over the
    /// task's E episodes (what the authors' logs record).
    pub returns: Vec<Vec<f64>>,
}

/// What a learning curve shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    /// Redundant steps (the paper's figures).
    Redundant,
    /// Mean undiscounted episode return.
    Return,
}

impl Metric {
    pub fn label(self) -> &'static str {
        match self {
            Metric::Redundant => "redundant steps",
            Metric::Return => "mean return",
        }
    }
}

impl RunData {
    pub fn n_tasks(&self) -> usize {
        self.redundant.len()
    }

    fn per_task(&self, metric: Metric) -> &[Vec<f64>] {
        match metric {
            Metric::Redundant => &self.redundant,
            Metric::Return => &self.returns,
        }
    }

    /// Mean over tasks per iteration (the paper's "Average").
    pub fn average(&self, metric: Metric) -> Vec<f64> {
        let tasks = self.per_task(metric);
        (0..self.env_steps.len())
            .map(|i| mean(&tasks.iter().map(|r| r[i]).collect::<Vec<_>>()))
            .collect()
    }

    /// Series `col`: 0 = average, 1 + k = task k.
    pub fn series(&self, metric: Metric, col: usize) -> Vec<f64> {
        if col == 0 {
            self.average(metric)
        } else {
            self.per_task(metric)[col - 1].clone()
        }
    }
}

/// A run's `curves.csv` as the report needs it: env steps per iteration, and redundant steps
/// and return per task and iteration.
#[derive(Clone, Debug, PartialEq)]
pub struct Curves {
    pub env_steps: Vec<f64>,
    pub redundant: Vec<Vec<f64>>,
    pub returns: Vec<Vec<f64>>,
}

/// Parses `curves.csv` text, checking what the report relies on: the columns it reads, one
/// row per task 0..N-1 for every iteration 1, 2, ... in order, finite numbers, at least one
/// complete iteration. Errors name `origin` and the line.
pub fn parse_curves(text: &str, origin: &str) -> Result<Curves> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| Error::invalid(origin.to_string(), format!("no column {name}")))
    };
    let (c_it, c_steps, c_task, c_red, c_ret) = (
        col("iteration")?,
        col("env_steps")?,
        col("task")?,
        col("redundant_steps")?,
        col("return")?,
    );
    // (line, iteration, task, env steps, redundant steps, return) of every row.
    let mut rows = Vec::new();
    for (n, line) in lines.enumerate() {
        let at = || format!("{origin}: line {}", n + 2);
        let f: Vec<&str> = line.split(',').collect();
        let num = |i: usize| {
            f.get(i)
                .and_then(|s| s.parse::<f64>().ok())
                .filter(|x| x.is_finite())
                .ok_or_else(|| Error::invalid(at(), "malformed row (a missing or non-finite number)"))
        };
        let whole = |i: usize| {
            f.get(i)
                .and_then(|s| s.parse::<usize>().ok())
                .ok_or_else(|| Error::invalid(at(), "malformed row (iteration and task are whole numbers)"))
        };
        rows.push((
            n + 2,
            whole(c_it)?,
            whole(c_task)?,
            num(c_steps)?,
            num(c_red)?,
            num(c_ret)?,
        ));
    }
    let Some(n_tasks) = rows.iter().map(|r| r.2 + 1).max() else {
        return Err(Error::invalid(origin.to_string(), "no iterations"));
    };
    if n_tasks > rows.len() {
        return Err(Error::invalid(
            origin.to_string(),
            format!("task {} but only {} rows: rows missing", n_tasks - 1, rows.len()),
        ));
    }
    let mut env_steps = Vec::new();
    let mut redundant = vec![Vec::new(); n_tasks];
    let mut returns = vec![Vec::new(); n_tasks];
    for (r, &(line, it, task, steps, red, ret)) in rows.iter().enumerate() {
        let (want_it, want_task) = (r / n_tasks + 1, r % n_tasks);
        if (it, task) != (want_it, want_task) {
            return Err(Error::invalid(
                format!("{origin}: line {line}"),
                format!(
                    "iteration {it}, task {task} where iteration {want_it}, task {want_task} should come ({n_tasks} tasks, one row each per iteration): rows missing or out of order"
                ),
            ));
        }
        if task == 0 {
            env_steps.push(steps);
        }
        redundant[task].push(red);
        returns[task].push(ret);
    }
    if rows.len() % n_tasks != 0 {
        return Err(Error::invalid(
            origin.to_string(),
            format!(
                "the last iteration, {}, is incomplete: {n_tasks} tasks, fewer rows",
                env_steps.len()
            ),
        ));
    }
    Ok(Curves {
        env_steps,
        redundant,
        returns,
    })
}

/// Reads one run folder (`config.toml`, `run.toml` and `curves.csv`).
pub fn load_run(dir: &Path) -> Result<RunData> {
    let FolderRun {
        config,
        record,
        identity,
    } = provenance::of_folder(dir)?;
    let path = dir.join("curves.csv");
    let Curves {
        env_steps,
        redundant,
        returns,
    } = parse_curves(&read_text(&path)?, &path.display().to_string())?;
    let name = dir.file_name().unwrap_or_default().to_string_lossy();
    Ok(RunData {
        dir: dir.to_path_buf(),
        variant: variant_of(&name, config.method, config.rollouts, config.seed),
        config,
        record,
        identity,
        env_steps,
        redundant,
        returns,
    })
}

/// The runs of a report and what it must say about them.
#[derive(Clone, Debug)]
pub struct Found {
    pub runs: Vec<RunData>,
    /// Warnings for the reader: runs reached twice and counted once, cells of an experiment
    /// missing or short of its iterations.
    pub warnings: Vec<String>,
}

/// Whether a folder met while walking is a folder `--force` moved aside (`NAME.old-K`),
/// a checkpoint, or a temporary: never runs of the experiment.
fn skipped(dir: &Path) -> bool {
    let name = dir.file_name().unwrap_or_default().to_string_lossy();
    let moved_aside = name
        .rsplit_once(".old-")
        .is_some_and(|(_, k)| !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()));
    moved_aside || name.starts_with('.') || name.starts_with("checkpoint")
}

/// Every run folder under the given folders (a folder holding `curves.csv`, at any depth up
/// to 3, so the folders of several shards merge into one report), each counted once, all
/// checked to be comparable: one map by content; each run once (the same run reached twice,
/// through a copy or a link, counts once; two different runs of one method, E, variant and
/// seed are refused); one set of settings per method × E × variant; every run of an
/// experiment folder as its `cells.toml` records it. Errors name the folders and the keys.
pub fn find_runs(dirs: &[PathBuf]) -> Result<Found> {
    fn walk(dir: &Path, depth: usize, out: &mut Vec<PathBuf>) {
        if dir.join("curves.csv").is_file() && dir.join("config.toml").is_file() {
            out.push(dir.to_path_buf());
            return;
        }
        if depth == 0 {
            return;
        }
        if let Ok(entries) = std::fs::read_dir(dir) {
            let mut subs: Vec<PathBuf> = entries
                .filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.is_dir() && !skipped(p))
                .collect();
            subs.sort();
            for s in subs {
                walk(&s, depth - 1, out);
            }
        }
    }
    let names = || {
        dirs.iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut found = Vec::new();
    for d in dirs {
        if !d.is_dir() {
            return Err(Error::invalid(d.display().to_string(), "not a folder"));
        }
        walk(d, 3, &mut found);
    }
    // One folder reached by two paths (a link, `.` or `..`) is read once.
    let mut warnings = Vec::new();
    let mut seen: BTreeMap<PathBuf, PathBuf> = BTreeMap::new();
    for d in found {
        let canonical = std::fs::canonicalize(&d).map_err(|e| Error::io(&d, e))?;
        match seen.get(&canonical) {
            Some(first) if first != &d => warnings.push(format!(
                "{} and {} are one folder; read once",
                first.display(),
                d.display()
            )),
            Some(_) => {}
            None => {
                seen.insert(canonical, d);
            }
        }
    }
    let mut runs: Vec<RunData> = seen
        .values()
        .map(|d| stop_point("the report").and_then(|()| load_run(d)))
        .collect::<Result<_>>()?;
    runs.sort_by(|a, b| a.dir.cmp(&b.dir));
    if runs.is_empty() {
        return Err(Error::invalid(
            names(),
            "no runs found (folders with config.toml and curves.csv)",
        ));
    }
    // One report is of one world: one map by content, whatever its file is called.
    let mut maps: BTreeMap<&str, Vec<&RunData>> = BTreeMap::new();
    for r in &runs {
        maps.entry(&r.record.map_hash).or_default().push(r);
    }
    if maps.len() > 1 {
        let list: Vec<String> = maps
            .iter()
            .map(|(hash, rs)| {
                format!(
                    "map {} (hash {hash}): {} runs, e.g. {}",
                    rs[0].record.map_name,
                    rs.len(),
                    rs[0].dir.display()
                )
            })
            .collect();
        return Err(Error::invalid(
            names(),
            format!(
                "runs of different maps cannot share a report; report them apart: {}",
                list.join("; ")
            ),
        ));
    }
    // Runs in an experiment folder are checked against its record before anything is
    // merged, so a cell retrained by hand is named as such.
    let mut records = Vec::new();
    for d in dirs {
        if let Some(record) = ExperimentRecord::load(d)? {
            let root = std::fs::canonicalize(d).map_err(|e| Error::io(d, e))?;
            records.push((d.clone(), root, record));
        }
    }
    let recorded = as_recorded(&runs, &records, &mut warnings)?;
    let runs = once_each(runs, &recorded, &mut warnings)?;
    same_settings_per_group(&runs)?;
    cut_to_shortest(&runs, &mut warnings);
    for (dir, _, record) in &records {
        missing_cells(dir, record, &runs, &mut warnings);
    }
    Ok(Found { runs, warnings })
}

/// A group of runs averaged together: method, E and variant.
type GroupKey = (Method, usize, Option<String>);

/// A run's cell: method, E, variant and seed.
type CellKey = (Method, usize, Option<String>, u64);

fn cell_key(r: &RunData) -> CellKey {
    (r.config.method, r.config.rollouts, r.variant.clone(), r.config.seed)
}

/// Keeps each run once. Folders of one identity whose curves agree (copies, whatever their
/// folders are called, or a copy of an earlier stage) count once, with a warning: the
/// longer, else the one an experiment records (its folder name gives its variant), else the
/// first. Two different runs in one cell are refused, naming both folders; so is one
/// identity with curves that disagree.
fn once_each(runs: Vec<RunData>, recorded: &BTreeSet<PathBuf>, warnings: &mut Vec<String>) -> Result<Vec<RunData>> {
    let rank = |r: &RunData| {
        let in_record = std::fs::canonicalize(&r.dir).is_ok_and(|c| recorded.contains(&c));
        (r.env_steps.len(), in_record)
    };
    let mut by_id: BTreeMap<String, RunData> = BTreeMap::new();
    for r in runs {
        let Some(other) = by_id.get(&r.identity.id) else {
            by_id.insert(r.identity.id.clone(), r);
            continue;
        };
        let n = other.env_steps.len().min(r.env_steps.len());
        let agree = other.env_steps[..n] == r.env_steps[..n]
            && other.redundant.iter().zip(&r.redundant).all(|(a, b)| a[..n] == b[..n]);
        if !agree {
            return Err(Error::invalid(
                format!("{} and {}", other.dir.display(), r.dir.display()),
                "the same run (one identity) with curves that differ: one of them was not trained by this sef on this machine kind and backend, or its files were changed; report them apart",
            ));
        }
        let (keep, drop) = if rank(&r) > rank(other) {
            (r, other.clone())
        } else {
            (other.clone(), r)
        };
        warnings.push(format!(
            "{} and {} are the same run; counted once ({})",
            keep.dir.display(),
            drop.dir.display(),
            keep.dir.display()
        ));
        by_id.insert(keep.identity.id.clone(), keep);
    }
    let mut kept: BTreeMap<CellKey, RunData> = BTreeMap::new();
    for r in by_id.into_values() {
        let key = cell_key(&r);
        if let Some(other) = kept.get(&key) {
            return Err(Error::invalid(
                format!("{} and {}", other.dir.display(), r.dir.display()),
                format!(
                    "two different runs of {} E = {} seed {}{}: {}; a report counts each cell once: report them apart",
                    r.config.method,
                    r.config.rollouts,
                    r.config.seed,
                    r.variant.as_ref().map_or(String::new(), |v| format!(" variant {v}")),
                    changed_keys(&other.identity.settings, &r.identity.settings).join(", ")
                ),
            ));
        }
        kept.insert(key, r);
    }
    let mut runs: Vec<RunData> = kept.into_values().collect();
    runs.sort_by(|a, b| a.dir.cmp(&b.dir));
    Ok(runs)
}

/// Warns of every group (method × E × variant) whose runs have different lengths: the
/// report cuts the group to its shortest run.
fn cut_to_shortest(runs: &[RunData], warnings: &mut Vec<String>) {
    let mut lengths: BTreeMap<GroupKey, Vec<(usize, &Path)>> = BTreeMap::new();
    for r in runs {
        let key = (r.config.method, r.config.rollouts, r.variant.clone());
        lengths.entry(key).or_default().push((r.env_steps.len(), &r.dir));
    }
    for ((method, e, variant), mut ls) in lengths {
        ls.sort();
        let (short, long) = (ls[0], ls[ls.len() - 1].0);
        if short.0 < long {
            let of = variant.map_or(String::new(), |v| format!(" variant {v}"));
            warnings.push(format!(
                "runs of {method} E = {e}{of} have {} to {long} iterations: the group is reported over its first {} (the shortest: {})",
                short.0,
                short.0,
                short.1.display()
            ));
        }
    }
}

/// Refuses a group (method × E × variant) whose runs differ in anything but their seed:
/// averaging over them would mix settings.
fn same_settings_per_group(runs: &[RunData]) -> Result<()> {
    let mut first: BTreeMap<GroupKey, (&RunData, toml::Table)> = BTreeMap::new();
    for r in runs {
        let mut settings = r.identity.settings.clone();
        settings.remove("seed");
        let key = (r.config.method, r.config.rollouts, r.variant.clone());
        match first.get(&key) {
            None => {
                first.insert(key, (r, settings));
            }
            Some((a, theirs)) if *theirs != settings => {
                return Err(Error::invalid(
                    format!("{} and {}", a.dir.display(), r.dir.display()),
                    format!(
                        "runs of {} E = {} with different settings cannot be averaged: {}; report them apart, or make them variants of one experiment",
                        r.config.method,
                        r.config.rollouts,
                        changed_keys(theirs, &settings).join(", ")
                    ),
                ));
            }
            Some(_) => {}
        }
    }
    Ok(())
}

/// Checks every run in an experiment folder against the folder's record (`cells.toml`): a
/// run in a cell's folder must be that cell's run (refused otherwise, naming the keys); a
/// run the record does not name is a warning. Returns the run folders the records name.
fn as_recorded(
    runs: &[RunData],
    records: &[(PathBuf, PathBuf, ExperimentRecord)],
    warnings: &mut Vec<String>,
) -> Result<BTreeSet<PathBuf>> {
    let mut named = BTreeSet::new();
    for r in runs {
        let canonical = std::fs::canonicalize(&r.dir).map_err(|e| Error::io(&r.dir, e))?;
        let name = canonical.file_name().unwrap_or_default().to_string_lossy().into_owned();
        for (dir, root, record) in records {
            if canonical.parent() != Some(root.as_path()) {
                continue;
            }
            let Some(cell) = record.cells.get(&name) else {
                warnings.push(format!(
                    "{} is not a cell of the experiment in {} (its cells.toml does not name it); counted as a run of its own settings",
                    r.dir.display(),
                    dir.display()
                ));
                continue;
            };
            if cell.id != r.identity.id {
                return Err(Error::invalid(
                    r.dir.display().to_string(),
                    format!(
                        "is not the run {} records for it: {}; retrained by hand? move it out of the experiment folder, or rerun the cell",
                        dir.join(crate::provenance::EXPERIMENT_RECORD).display(),
                        changed_keys(&record.cell_settings(&name).unwrap_or_default(), &r.identity.settings).join(", ")
                    ),
                ));
            }
            named.insert(canonical.clone());
        }
    }
    Ok(named)
}

/// Warns of the cells of experiment folder `dir`'s grid (its record's cells and the grid its
/// experiment.toml names) that no run of the report holds in full: a cell counts as there
/// when a run of its identity (in any folder: a copied shard's) has the iterations.
fn missing_cells(dir: &Path, record: &ExperimentRecord, runs: &[RunData], warnings: &mut Vec<String>) {
    let longest = |id: &str| {
        runs.iter()
            .filter(|r| r.identity.id == id)
            .map(|r| r.env_steps.len())
            .max()
    };
    let mut expected: Vec<&String> = record.cells.keys().chain(&record.grid).collect();
    expected.sort();
    expected.dedup();
    let missing: Vec<String> = expected
        .iter()
        .filter_map(|c| match record.cells.get(*c).and_then(|cell| longest(&cell.id)) {
            Some(n) if n >= record.iterations => None,
            Some(n) => Some(format!("{c} ({n} of {} iterations)", record.iterations)),
            None => Some(format!("{c} (not run)")),
        })
        .collect();
    if !missing.is_empty() {
        let shown: Vec<&str> = missing.iter().take(12).map(String::as_str).collect();
        warnings.push(format!(
            "the grid of {} is incomplete: {} of {} cells missing or short: {}{}",
            dir.display(),
            missing.len(),
            expected.len(),
            shown.join(", "),
            if missing.len() > shown.len() { ", ..." } else { "" }
        ));
    }
}

/// Runs grouped by (rollouts, method, variant), seeds inside, all cut to their common length.
pub type Groups = BTreeMap<(usize, Method, Option<String>), Vec<RunData>>;

pub fn group(runs: &[RunData]) -> Groups {
    let mut groups: Groups = BTreeMap::new();
    for r in runs {
        groups
            .entry((r.config.rollouts, r.config.method, r.variant.clone()))
            .or_default()
            .push(r.clone());
    }
    for g in groups.values_mut() {
        let n = g.iter().map(|r| r.env_steps.len()).min().unwrap_or(0);
        for r in g.iter_mut() {
            r.env_steps.truncate(n);
            r.redundant.iter_mut().chain(&mut r.returns).for_each(|t| t.truncate(n));
        }
    }
    groups
}

/// One row of the summary table.
#[derive(Clone, Debug)]
pub struct SummaryRow {
    pub method: Method,
    pub variant: Option<String>,
    pub rollouts: usize,
    pub seeds: usize,
    pub iterations: usize,
    /// Mean redundant steps over all iterations (the area under the curve per iteration).
    pub auc: Estimate,
    /// Mean over the last 10 iterations.
    pub final_redundant: Estimate,
    /// Million env steps until the smoothed average first drops to the threshold.
    pub steps_to_threshold: Option<Estimate>,
    pub reached: usize,
    /// IQM over tasks × seeds of the final per-task redundant steps.
    pub iqm_final: f64,
}

/// The summary of every (method, rollouts) group; `threshold` in redundant steps.
pub fn summarize(groups: &Groups, threshold: f64) -> Vec<SummaryRow> {
    let mut rows = Vec::new();
    for (i, ((rollouts, method, variant), runs)) in groups.iter().enumerate() {
        let (rollouts, method) = (*rollouts, *method);
        let n = runs[0].env_steps.len();
        let seed = 1000 + i as u64;
        let tail = |s: &[f64]| mean(&s[n.saturating_sub(10)..]);
        let auc: Vec<f64> = runs.iter().map(|r| mean(&r.average(Metric::Redundant))).collect();
        let fin: Vec<f64> = runs.iter().map(|r| tail(&r.average(Metric::Redundant))).collect();
        let hit: Vec<f64> = runs
            .iter()
            .filter_map(|r| {
                moving_average(&r.average(Metric::Redundant))
                    .iter()
                    .position(|&y| y <= threshold)
                    .map(|i| r.env_steps[i] / 1e6)
            })
            .collect();
        let per_task: Vec<f64> = runs.iter().flat_map(|r| r.redundant.iter().map(|t| tail(t))).collect();
        rows.push(SummaryRow {
            method,
            variant: variant.clone(),
            rollouts,
            seeds: runs.len(),
            iterations: n,
            auc: bootstrap(&auc, seed),
            final_redundant: bootstrap(&fin, seed + 1),
            steps_to_threshold: (!hit.is_empty()).then(|| bootstrap(&hit, seed + 2)),
            reached: hit.len(),
            iqm_final: iqm(&per_task),
        });
    }
    rows
}

fn summary_csv(rows: &[SummaryRow]) -> String {
    let mut s = String::from(
        "method,variant,rollouts,seeds,iterations,auc,auc_lo,auc_hi,final,final_lo,final_hi,msteps_to_threshold,msteps_lo,msteps_hi,reached,iqm_final\n",
    );
    for r in rows {
        let t = r
            .steps_to_threshold
            .map_or(",,".to_string(), |e| format!("{},{},{}", e.mean, e.lo, e.hi));
        writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{t},{},{}",
            r.method,
            r.variant.as_deref().unwrap_or(""),
            r.rollouts,
            r.seeds,
            r.iterations,
            r.auc.mean,
            r.auc.lo,
            r.auc.hi,
            r.final_redundant.mean,
            r.final_redundant.lo,
            r.final_redundant.hi,
            r.reached,
            r.iqm_final
        )
        .unwrap();
    }
    s
}

/// The summary as a Markdown table; a variant column where the runs have variants.
fn summary_md(rows: &[SummaryRow], threshold: f64) -> String {
    let variants = rows.iter().any(|r| r.variant.is_some());
    let (head, rule) = if variants { (" variant |", "---|") } else { ("", "") };
    let mut s = format!(
        "| method |{head} E | seeds | mean redundant steps over training (AUC) | final redundant steps (last 10 it.) | M env steps to ≤ {threshold} | IQM final (tasks × seeds) |\n|---|{rule}---|---|---|---|---|---|\n"
    );
    for r in rows {
        let t = r.steps_to_threshold.map_or("not reached".to_string(), |e| {
            format!("{e} ({}/{} seeds)", r.reached, r.seeds)
        });
        let variant = if variants {
            format!(" {} |", r.variant.as_deref().unwrap_or("-"))
        } else {
            String::new()
        };
        writeln!(
            s,
            "| {} |{variant} {} | {} | {} | {} | {t} | {:.2} |",
            r.method, r.rollouts, r.seeds, r.auc, r.final_redundant, r.iqm_final
        )
        .unwrap();
    }
    s
}

/// How the Z maps are coloured: on [0, 1], auto-scaled per panel, or both.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ZmapScale {
    Fixed,
    Auto,
    Both,
}

/// What a report needs to know beyond the runs.
#[derive(Clone, Debug)]
pub struct ReportOptions {
    /// Redundant-steps level for "steps to threshold".
    pub threshold: f64,
    /// The task pairs of the Z maps.
    pub pairs: Vec<(usize, usize)>,
    /// The E of the run the Z maps show (the smallest if None).
    pub zmap_rollouts: Option<usize>,
    /// Fixed, auto-scaled or both.
    pub zmap_scale: ZmapScale,
    /// A title (the experiment's name).
    pub title: String,
    /// Text of the experiment config, quoted in report.md.
    pub config_text: Option<String>,
    /// The resolved settings of the runs (from the experiment's record), quoted too.
    pub settings_text: Option<String>,
    /// Warnings about the runs ([`Found::warnings`]), listed at the top of report.md.
    pub warnings: Vec<String>,
    /// Reference runs to compare the returns with ([`reference`]).
    pub reference: Option<reference::Reference>,
}

/// The map of a run: the checkpoint's copy, else the config's path.
pub fn run_map(run: &RunData) -> Result<Map> {
    let copy = run.dir.join("checkpoint").join("map.toml");
    if copy.is_file() {
        Map::parse(&read_text(&copy)?, &copy.display().to_string())
    } else {
        Map::load(&run.config.map)
    }
}

/// Writes the whole report into `out`; returns the files written.
/// Every file is written into a folder staged inside `out` and moved into place at the end
/// (each move atomic, all within milliseconds), so a report stopped or killed while it draws
/// leaves the previous report whole, not a mix of old and new files.
pub fn write_report(runs: &[RunData], out: &Path, opts: &ReportOptions) -> Result<Vec<String>> {
    if out.join("meta.json").is_file() {
        return Err(Error::invalid(
            out.display().to_string(),
            "is a checkpoint folder, which the run's next save replaces: write the report elsewhere",
        ));
    }
    create_dir(out)?;
    let staged = Staged::beside(&out.join("report"))?;
    let files = write_report_into(runs, staged.path(), opts)?;
    for f in &files {
        let from = staged.path().join(f);
        std::fs::rename(&from, out.join(f)).map_err(|e| Error::io(&out.join(f), e))?;
        if f.ends_with(".png") {
            let svg = Path::new(f).with_extension("svg");
            std::fs::rename(staged.path().join(&svg), out.join(&svg)).map_err(|e| Error::io(&out.join(&svg), e))?;
        }
    }
    Ok(files)
}

fn write_report_into(runs: &[RunData], out: &Path, opts: &ReportOptions) -> Result<Vec<String>> {
    let groups = group(runs);
    let rows = summarize(&groups, opts.threshold);
    let mut files = Vec::new();
    write_atomic(&out.join("summary.csv"), summary_csv(&rows).as_bytes())?;
    write_atomic(&out.join("summary.md"), summary_md(&rows, opts.threshold).as_bytes())?;
    files.extend(["summary.csv".to_string(), "summary.md".to_string()]);

    let map = run_map(&runs[0])?;
    let mut md = format!(
        "# {}\n\nsef {} · map `{}` (hash {})\n\n",
        opts.title,
        env!("CARGO_PKG_VERSION"),
        map.name,
        map.hash()
    );
    if !opts.warnings.is_empty() {
        writeln!(md, "**Warnings**\n").unwrap();
        for w in &opts.warnings {
            writeln!(md, "- {w}").unwrap();
        }
        writeln!(md).unwrap();
    }
    let mut variants: Vec<Option<String>> = runs.iter().map(|r| r.variant.clone()).collect();
    variants.sort();
    variants.dedup();
    writeln!(md, "## Learning curves\n\nRows: episodes per task per iteration (E); columns: the average over tasks and each task. Mean over seeds of the paper's moving average (±5 iterations), shaded: 95% percentile-bootstrap interval over seeds. Redundant steps = actions taken + remaining distance − start distance (0 when optimal).\n").unwrap();
    // One figure with a curve per method × variant while the palette tells them apart, one
    // figure per variant beyond that.
    stop_point("the report")?;
    if figures::curves_per_panel(&groups) <= PALETTE.len() {
        figures::learning_curves(&groups, Metric::Redundant, None, &out.join("curves"), &opts.title)?;
        files.push("curves.png".into());
        writeln!(md, "![learning curves](curves.png)\n").unwrap();
    } else {
        for v in &variants {
            let name = format!("curves{}", suffix(v));
            let of_variant: Vec<RunData> = runs.iter().filter(|r| &r.variant == v).cloned().collect();
            let title = format!("{}: {}", opts.title, v.as_deref().unwrap_or("no variant"));
            stop_point("the report")?;
            figures::learning_curves(&group(&of_variant), Metric::Redundant, None, &out.join(&name), &title)?;
            writeln!(md, "![learning curves, {title}]({name}.png)\n").unwrap();
            files.push(format!("{name}.png"));
        }
    }
    writeln!(
        md,
        "## Summary\n\nEach cell: mean over seeds [95% bootstrap CI].\n\n{}",
        summary_md(&rows, opts.threshold)
    )
    .unwrap();
    if let Some(r) = &opts.reference {
        reference_section(&groups, &variants, r, opts, out, &mut md, &mut files)?;
    }
    for v in &variants {
        stop_point("the report")?;
        let of_variant: Vec<&RunData> = runs.iter().filter(|r| &r.variant == v).collect();
        z_sections(&of_variant, v, &map, opts, out, &mut md, &mut files)?;
    }
    if let Some(cfg) = &opts.config_text {
        writeln!(md, "## Configuration\n\n```toml\n{}\n```\n", cfg.trim_end()).unwrap();
    }
    if let Some(settings) = &opts.settings_text {
        writeln!(md, "## The runs' settings (cells.toml)\n\nWhat every run of each variant was trained with, resolved (map and start table by content hash); the cells' own method, E and seed aside.\n\n```toml\n{}\n```\n", settings.trim_end()).unwrap();
    }
    writeln!(
        md,
        "## Runs\n\n{} runs: {}\n",
        runs.len(),
        runs.iter()
            .map(|r| format!("`{}`", r.dir.file_name().unwrap_or_default().to_string_lossy()))
            .collect::<Vec<_>>()
            .join(", ")
    )
    .unwrap();
    write_atomic(&out.join("report.md"), md.as_bytes())?;
    files.push("report.md".into());
    Ok(files)
}

/// The runs' returns against reference runs: the figure, `reference.csv` and a table.
fn reference_section(
    groups: &Groups,
    variants: &[Option<String>],
    r: &reference::Reference,
    opts: &ReportOptions,
    out: &Path,
    md: &mut String,
    files: &mut Vec<String>,
) -> Result<()> {
    // Named from the report's folder (`out` is its staging folder, inside it), as the
    // folder's experiment.toml names it: the same text from any working folder.
    let path = crate::files::relative_to(&r.path, out.parent().unwrap_or(out));
    writeln!(
        md,
        "## Against {}\n\nThe reference file `{}` (hash {}). Solid: the mean return over tasks of this report's runs (mean over seeds of the moving average, 95% bootstrap band); dashed: the reference run of the same method and E, same moving average.\n",
        r.label,
        path.display(),
        r.hash
    )
    .unwrap();
    // The reference in its method's colour: one figure per variant where there are several.
    for v in variants {
        stop_point("the report")?;
        let of_variant: Groups = groups
            .iter()
            .filter(|(k, _)| &k.2 == v)
            .map(|(k, g)| (k.clone(), g.clone()))
            .collect();
        let (name, of) = match v {
            Some(v) if variants.len() > 1 => (format!("returns_{v}"), format!(", variant {v}")),
            _ => ("returns".to_string(), String::new()),
        };
        let title = format!("{}{of}: mean return against {}", opts.title, r.label);
        figures::learning_curves(&of_variant, Metric::Return, Some(r), &out.join(&name), &title)?;
        writeln!(md, "![returns{of}]({name}.png)\n").unwrap();
        files.push(format!("{name}.png"));
    }
    let rows = reference::compare(groups, r);
    write_atomic(&out.join("reference.csv"), reference::comparison_csv(&rows).as_bytes())?;
    files.push("reference.csv".to_string());
    let inside = rows.iter().filter(|c| c.inside() == Some(true)).count();
    let judged = rows.iter().filter(|c| c.inside().is_some()).count();
    writeln!(
        md,
        "Each reference value against the 95% prediction interval of this report's seeds (mean ± t·sd·√(1 + 1/n), where one more seed falls 95% of the time): the mean return over the iterations shown and the cumulative env steps at the last of them (fewer: shorter episodes, learnt sooner). {inside} of {judged} inside; the numbers are in `reference.csv`.\n"
    )
    .unwrap();
    let mut unmatched: BTreeMap<Method, BTreeSet<usize>> = BTreeMap::new();
    for (e, m, _) in groups.keys().filter(|(e, m, _)| !r.runs.contains_key(&(*m, *e))) {
        unmatched.entry(*m).or_default().insert(*e);
    }
    let unmatched: Vec<String> = unmatched
        .iter()
        .map(|(m, es)| {
            format!(
                "{m} at E = {}",
                es.iter().map(|e| e.to_string()).collect::<Vec<_>>().join(", ")
            )
        })
        .collect();
    if !unmatched.is_empty() {
        writeln!(md, "No reference run for {}.\n", unmatched.join("; ")).unwrap();
    }
    writeln!(md, "{}", reference::comparison_md(&rows)).unwrap();
    Ok(())
}

/// File-name suffix of a variant's figures (none without variants).
fn suffix(variant: &Option<String>) -> String {
    variant.as_ref().map_or(String::new(), |v| format!("_{v}"))
}

/// The Z map of one run and Z's agreement with the oracle over the Z runs of `runs` (one
/// variant's), into `out` and `md`.
fn z_sections(
    runs: &[&RunData],
    variant: &Option<String>,
    map: &Map,
    opts: &ReportOptions,
    out: &Path,
    md: &mut String,
    files: &mut Vec<String>,
) -> Result<()> {
    let z_runs: Vec<&RunData> = runs
        .iter()
        .copied()
        .filter(|r| r.config.method == Method::Z && r.dir.join("zmaps.csv").is_file())
        .collect();
    let shown = z_runs
        .iter()
        .filter(|r| opts.zmap_rollouts.is_none_or(|e| r.config.rollouts == e))
        .min_by_key(|r| (r.config.rollouts, r.config.seed));
    let Some(first) = shown else {
        return Ok(());
    };
    let (sfx, of) = (
        suffix(variant),
        variant.as_ref().map_or(String::new(), |v| format!(", variant {v}")),
    );
    let zmaps = figures::ZMaps::load(&first.dir.join("zmaps.csv"), map)?;
    let run_name = first.dir.file_name().unwrap_or_default().to_string_lossy();
    writeln!(md, "## Sharing confidence (paper Figs. 4-6){of}\n\nRaw Z_ij(share | s) on every free cell of one run (`{run_name}`: E = {}, seed {}) at several iterations (no Z_c, no blur).", first.config.rollouts, first.config.seed).unwrap();
    let scales: &[(figures::Scale, &str, &str)] = match opts.zmap_scale {
        ZmapScale::Fixed => &[(figures::Scale::Fixed, "", "on the fixed scale [0, 1]")],
        ZmapScale::Auto => &[(
            figures::Scale::Auto,
            "_auto",
            "each panel auto-scaled to its own range, as the authors drew them",
        )],
        ZmapScale::Both => &[
            (figures::Scale::Fixed, "", "on the fixed scale [0, 1]"),
            (
                figures::Scale::Auto,
                "_auto",
                "each panel auto-scaled to its own range, as the authors drew them (so they cannot show whether Z passed Z_c)",
            ),
        ],
    };
    for &(i, j) in &opts.pairs {
        if i >= map.n_tasks() || j >= map.n_tasks() || i >= j {
            return Err(Error::invalid(
                "report pair",
                format!("expected two tasks i < j of 0..{}, got ({i}, {j})", map.n_tasks()),
            ));
        }
        for &(scale, tag, how) in scales {
            stop_point("the report")?;
            let name = format!("zmap_{i}_{j}{tag}{sfx}");
            zmaps.draw(
                map,
                (i, j),
                scale,
                &out.join(&name),
                &format!("Z(share | s), tasks {i} & {j}: {run_name}"),
            )?;
            files.push(format!("{name}.png"));
            writeln!(md, "\nTasks {i} and {j}, {how}:\n\n![Z map {i} {j}]({name}.png)").unwrap();
        }
    }
    writeln!(md).unwrap();
    let fields = distance_fields(map);
    let oracle = Oracle::new(map, &fields, OracleSource::Auto).expect("auto oracle exists");
    let all: Vec<figures::ZMaps> = z_runs
        .iter()
        .map(|r| figures::ZMaps::load(&r.dir.join("zmaps.csv"), map))
        .collect::<Result<_>>()?;
    let labelled: Vec<(usize, &figures::ZMaps)> =
        z_runs.iter().zip(&all).map(|(r, z)| (r.config.rollouts, z)).collect();
    let name = format!("z_agreement{sfx}");
    stop_point("the report")?;
    figures::agreement(&labelled, map, &oracle, &out.join(&name))?;
    write_atomic(
        &out.join(format!("{name}.csv")),
        figures::agreement_csv(&labelled, map, &oracle).as_bytes(),
    )?;
    files.extend([format!("{name}.png"), format!("{name}.csv")]);
    let name = format!("z_overlap{sfx}");
    write_atomic(
        &out.join(format!("{name}.csv")),
        figures::overlap_csv(&labelled, map, &fields).as_bytes(),
    )?;
    files.push(format!("{name}.csv"));
    let source = if map.regions.is_some() {
        "the map's regions"
    } else {
        "the computed oracle (no regions on this map)"
    };
    writeln!(md, "## Z against the oracle{of}\n\nPrecision and recall of Z's share decisions (Z(share | s) > 0.5) against {source}, per task pair, mean over seeds, by E; the numbers with 95% intervals, and the fraction of cells the oracle shares, are in `z_agreement{sfx}.csv`.\n\n![agreement](z_agreement{sfx}.png)\n\nHow Z follows what the tasks want: per pair, E and recorded iteration, the rank (Spearman) correlation over free cells between Z(share | s) and the overlap of the two tasks' sets of optimal actions (|A_i ∩ A_j| / |A_i ∪ A_j|; 1 where they want the same moves, 0 where none is shared), mean over seeds with its 95% interval, in `{name}.csv`.\n").unwrap();
    Ok(())
}
