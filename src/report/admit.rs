//! Which runs a report admits: one map, each run once (copies counted once, two runs of one
//! cell refused), one set of settings per method × E × variant, every run of an experiment
//! folder as its `cells.toml` records it, groups cut to their shortest run.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use super::runs::RunData;
use crate::error::{Error, Result};
use crate::method::Method;
use crate::provenance::{ExperimentRecord, changed_keys};

/// The runs of a report's folders `dirs` (`names` in messages) that it admits, with the
/// warnings for its reader: runs of one map by content, each once, one set of settings per
/// group, each run of an experiment folder checked against the folder's record first (so a
/// cell retrained by hand is named as such), every group cut to its shortest run.
pub fn admit(dirs: &[PathBuf], names: &str, runs: Vec<RunData>, warnings: &mut Vec<String>) -> Result<Vec<RunData>> {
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
            names.to_string(),
            format!(
                "runs of different maps cannot share a report; report them apart: {}",
                list.join("; ")
            ),
        ));
    }
    // Runs in an experiment folder are checked against its record before anything is
    // merged, so a cell retrained by hand is named as such; a record edited by hand is read
    // as its runs have it, and the edit named.
    let mut records = Vec::new();
    for d in dirs {
        if let Some(checked) = ExperimentRecord::load_checked(d)? {
            warnings.extend(checked.edits);
            let root = std::fs::canonicalize(d).map_err(|e| Error::io(d, e))?;
            records.push((d.clone(), root, checked.record));
        }
    }
    let recorded = as_recorded(&runs, &records, warnings)?;
    let runs = once_each(runs, &recorded, warnings)?;
    same_settings_per_group(&runs)?;
    cut_to_shortest(&runs, warnings);
    for (dir, _, record) in &records {
        missing_cells(dir, record, &runs, warnings);
    }
    Ok(runs)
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
