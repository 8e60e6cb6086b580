//! Provenance: what made a result. A run's identity is its resolved train config, with the
//! map and the start table by content, less the keys that only say where, how fast or how
//! long it runs; two runs with one identity give the same curves bit for bit (to the
//! shorter's length). Every run folder records its identity (`run.toml`), and an experiment
//! folder records each of its cells' (`cells.toml`), so a rerun with other settings, a
//! hand-edited config or a copied folder is caught instead of averaged in.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::config::{Starts, TrainConfig};
use crate::env::Map;
use crate::error::{Error, Result, read_input};
use crate::files::fingerprint;
use crate::method::Method;

/// Train-config keys that are not part of a run's identity: `map` (a path; the map's content
/// stands in its place), `iterations` (a run trained further continues the same curves),
/// and `backend` and `checkpoint_every`, which change where and how often, not what (the CPU
/// backends give the same bits; `tests` check it).
pub const NOT_IDENTITY: [&str; 4] = ["map", "iterations", "backend", "checkpoint_every"];

/// The name of a run folder's identity record.
pub const RUN_RECORD: &str = "run.toml";

/// A run's identity.
#[derive(Clone, Debug, PartialEq)]
pub struct Identity {
    /// A fingerprint of `settings`.
    pub id: String,
    /// The settings that decide the results: the config less [`NOT_IDENTITY`], with `map`
    /// the map's content hash and, for `starts = "table"`, `start_table` the table's.
    pub settings: toml::Table,
}

impl Identity {
    /// The identity of a run of `config` on `map` (whose text `map_hash` fingerprints), with
    /// start table text `table` (for `starts = "table"`).
    pub fn of(config: &TrainConfig, map_hash: &str, table: Option<&str>) -> Identity {
        let table_hash = table.map(|t| fingerprint(t.as_bytes()));
        Identity::with_table_hash(config, map_hash, table_hash.as_deref())
    }

    /// [`Identity::of`] with the start table given by its hash.
    pub fn with_table_hash(config: &TrainConfig, map_hash: &str, table_hash: Option<&str>) -> Identity {
        let mut settings = toml::Table::try_from(config).expect("configs serialize");
        for key in NOT_IDENTITY {
            settings.remove(key);
        }
        settings.insert("map".into(), map_hash.into());
        if config.starts == Starts::Table
            && let Some(h) = table_hash
        {
            settings.insert("start_table".into(), h.into());
        }
        Identity {
            id: fingerprint(toml::to_string(&settings).expect("tables serialize").as_bytes()),
            settings,
        }
    }
}

/// Each key whose value differs between `old` and `new`, as `key: old -> new` (`(none)`
/// for a key one side lacks), in key order.
pub fn changed_keys(old: &toml::Table, new: &toml::Table) -> Vec<String> {
    let mut keys: Vec<&String> = old.keys().chain(new.keys()).collect();
    keys.sort();
    keys.dedup();
    let show = |v: Option<&toml::Value>| v.map_or("(none)".to_string(), |v| v.to_string());
    keys.into_iter()
        .filter(|k| old.get(*k) != new.get(*k))
        .map(|k| format!("{k}: {} -> {}", show(old.get(k)), show(new.get(k))))
        .collect()
}

/// A run folder's record of what made it (`run.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRecord {
    /// The run's identity ([`Identity::id`]).
    pub id: String,
    pub map_name: String,
    /// Content hash of the map text the run trained on.
    pub map_hash: String,
    /// Content hash of its start table (`starts = "table"` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_table_hash: Option<String>,
    /// The sef that trained it.
    pub sef_version: String,
}

impl RunRecord {
    pub fn new(identity: &Identity, map: &Map, table: Option<&str>, config: &TrainConfig) -> Self {
        RunRecord {
            id: identity.id.clone(),
            map_name: map.name.clone(),
            map_hash: map.hash(),
            start_table_hash: table
                .filter(|_| config.starts == Starts::Table)
                .map(|t| fingerprint(t.as_bytes())),
            sef_version: env!("CARGO_PKG_VERSION").to_string(),
        }
    }

    pub fn to_toml(&self) -> String {
        format!(
            "# What made this run (written by sef; `sef report` and `sef train --resume` check it).\n{}",
            toml::to_string(self).expect("records serialize")
        )
    }

    /// Reads `dir/run.toml`, if the folder has one (runs of sef before it had none).
    pub fn load(dir: &Path) -> Result<Option<Self>> {
        let path = dir.join(RUN_RECORD);
        if !path.is_file() {
            return Ok(None);
        }
        let text = read_input(&path)?;
        toml::from_str(&text)
            .map(Some)
            .map_err(|e| Error::toml(&path.display().to_string(), "bad run record", &text, &e))
    }

    /// The identity of `config` with this record's map and start table.
    pub fn identity_of(&self, config: &TrainConfig) -> Identity {
        Identity::with_table_hash(config, &self.map_hash, self.start_table_hash.as_deref())
    }
}

/// One cell of an experiment folder's record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellRecord {
    /// The cell run's identity.
    pub id: String,
    /// The cell's shared settings: a key of [`ExperimentRecord::settings`] (its variant).
    pub settings: String,
    /// The cell's own keys of its identity settings ([`CELL_KEYS`]).
    pub method: Method,
    pub rollouts: usize,
    pub seed: u64,
}

impl CellRecord {
    /// The cell's own keys ([`CELL_KEYS`]) as identity settings.
    fn own(&self) -> toml::Table {
        let mut t = toml::Table::new();
        t.insert("method".into(), self.method.to_string().into());
        t.insert("rollouts".into(), (self.rollouts as i64).into());
        t.insert("seed".into(), (self.seed as i64).into());
        t
    }
}

/// What an experiment folder holds (`cells.toml`): the experiment, its map by content, the
/// iterations its runs are trained to, and each cell's identity. The first `sef experiment`
/// into a folder writes it; later ones may only add cells or raise the iterations.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentRecord {
    pub name: String,
    pub map_name: String,
    pub map_hash: String,
    pub iterations: usize,
    /// Whether the cells are of variants (`<method>-<variant>-e<E>-s<seed>`).
    pub variants: bool,
    /// The identity settings that the cells of each variant ("" without variants) share:
    /// all but [`CELL_KEYS`].
    pub settings: BTreeMap<String, toml::Table>,
    /// Every cell by run folder name.
    pub cells: BTreeMap<String, CellRecord>,
    /// The cells of the grid the folder's `experiment.toml` describes (a union of the grids
    /// run into it, which may name cells no run asked for: a report warns of those missing).
    #[serde(default)]
    pub grid: Vec<String>,
}

/// The name of an experiment folder's record.
pub const EXPERIMENT_RECORD: &str = "cells.toml";

/// Keys of a cell's identity that differ from cell to cell of one variant.
pub const CELL_KEYS: [&str; 3] = ["method", "rollouts", "seed"];

impl ExperimentRecord {
    /// The full identity settings of cell `name`.
    pub fn cell_settings(&self, name: &str) -> Option<toml::Table> {
        let cell = self.cells.get(name)?;
        let mut table = self.settings.get(&cell.settings)?.clone();
        table.extend(cell.own());
        Some(table)
    }

    /// Adds (or replaces) cell `name` of variant `variant` ("" for none): a run of `config`
    /// with `identity`.
    pub fn insert(&mut self, name: String, variant: &str, config: &TrainConfig, identity: &Identity) {
        let mut shared = identity.settings.clone();
        for k in CELL_KEYS {
            shared.remove(k);
        }
        self.settings.insert(variant.to_string(), shared);
        self.cells.insert(
            name,
            CellRecord {
                id: identity.id.clone(),
                settings: variant.to_string(),
                method: config.method,
                rollouts: config.rollouts,
                seed: config.seed,
            },
        );
    }

    pub fn to_toml(&self) -> String {
        format!(
            "# What this experiment folder holds (written by sef; reruns and `sef report` check it).\n{}",
            toml::to_string(self).expect("records serialize")
        )
    }

    pub fn parse(text: &str, origin: &str) -> Result<Self> {
        toml::from_str(text).map_err(|e| Error::toml(origin, "bad experiment record", text, &e))
    }

    /// Reads `dir/cells.toml`, if the folder has one.
    pub fn load(dir: &Path) -> Result<Option<Self>> {
        let path = dir.join(EXPERIMENT_RECORD);
        if !path.is_file() {
            return Ok(None);
        }
        Self::parse(&crate::error::read_text(&path)?, &path.display().to_string()).map(Some)
    }
}

/// An experiment folder's record as its runs have it ([`ExperimentRecord::load_checked`]).
#[derive(Clone, Debug)]
pub struct CheckedRecord {
    /// The record, with every cell that disagreed with itself (edited by hand) replaced by
    /// what the run in its folder records.
    pub record: ExperimentRecord,
    /// What was edited, for the reader: empty when the record is as sef wrote it.
    pub edits: Vec<String>,
}

impl ExperimentRecord {
    /// Reads `dir/cells.toml` (if any) and checks each cell against itself: its name is the
    /// folder name its method, E, variant and seed give, its id the fingerprint of its
    /// settings. A cell that is not was edited by hand; the runs' own records are the truth,
    /// so it is replaced by what the run in its folder records, and the edit is named key by
    /// key (cells.toml's value -> the run's), each distinct change once with the cells it
    /// touches. A cell retrained by hand (a record intact, a run of other settings in its
    /// folder) is no edit of the record: the report refuses it.
    pub fn load_checked(dir: &Path) -> Result<Option<CheckedRecord>> {
        let Some(original) = Self::load(dir)? else {
            return Ok(None);
        };
        let mut record = original.clone();
        let mut changes: BTreeMap<Vec<String>, Vec<String>> = BTreeMap::new();
        let mut runless = Vec::new();
        for (name, cell) in &original.cells {
            let name = name.clone();
            let variant = Some(cell.settings.as_str()).filter(|v| !v.is_empty());
            let named = crate::runs::run_name(cell.method, variant, cell.rollouts, cell.seed);
            let recorded = original.cell_settings(&name);
            let intact = recorded
                .as_ref()
                .is_some_and(|s| fingerprint(toml::to_string(s).expect("tables serialize").as_bytes()) == cell.id);
            if name == named && intact {
                continue;
            }
            // The run in the folder its keys name, else in the one the record names.
            let found = [&named, &name]
                .into_iter()
                .find(|n| dir.join(n).join(RUN_RECORD).is_file())
                .and_then(|n| of_folder(&dir.join(n)).ok().map(|run| (n, run)));
            let Some((folder, run)) = found else {
                runless.push(name);
                continue;
            };
            // The run's variant is in its folder's name, as a report reads it.
            let c = &run.config;
            let truly_variant = crate::runs::variant_of(folder, c.method, c.rollouts, c.seed).unwrap_or_default();
            let truly = folder.clone();
            let mut keys = match &recorded {
                Some(recorded) => changed_keys(recorded, &run.identity.settings),
                None => {
                    let shown = |v: &str| {
                        if v.is_empty() {
                            "(none)".to_string()
                        } else {
                            format!("`{v}`")
                        }
                    };
                    vec![format!(
                        "settings: {} (no such variant in the record) -> {}",
                        shown(&cell.settings),
                        shown(&truly_variant)
                    )]
                }
            };
            if name != truly {
                keys.insert(0, format!("name: {name} -> {truly}"));
            }
            if keys.is_empty() {
                keys.push(format!("id: {} -> {}", cell.id, run.identity.id));
            }
            record.cells.remove(&name);
            record.insert(truly.clone(), &truly_variant, c, &run.identity);
            changes.entry(keys).or_default().push(truly);
        }
        // A cell of the grid with a run in its folder that the record has lost.
        for name in &original.grid {
            if original.cells.contains_key(name) || record.cells.contains_key(name) {
                continue;
            }
            if let Ok(run) = of_folder(&dir.join(name)) {
                let c = &run.config;
                let variant = crate::runs::variant_of(name, c.method, c.rollouts, c.seed).unwrap_or_default();
                record.insert(name.clone(), &variant, c, &run.identity);
                changes
                    .entry(vec![format!("[cells.{name}]: (none) -> its run's")])
                    .or_default()
                    .push(name.clone());
            }
        }
        // What every cell shares: the map (by content, as the runs record it) and whether
        // the cells are of variants.
        let any_run = record
            .cells
            .keys()
            .find_map(|n| RunRecord::load(&dir.join(n)).ok().flatten());
        let mut shared = Vec::new();
        if let Some(run) = any_run {
            for (key, held, truth) in [
                ("map_hash", &mut record.map_hash, run.map_hash),
                ("map_name", &mut record.map_name, run.map_name),
            ] {
                if *held != truth {
                    shared.push(format!("{key}: {held:?} -> {truth:?}"));
                    *held = truth;
                }
            }
        }
        let variants = record.cells.values().any(|c| !c.settings.is_empty());
        if !record.cells.is_empty() && record.variants != variants {
            shared.push(format!("variants: {} -> {variants}", record.variants));
            record.variants = variants;
        }
        if !shared.is_empty() {
            changes.entry(shared).or_default().extend(record.cells.keys().cloned());
        }
        let path = dir.join(EXPERIMENT_RECORD);
        let mut edits: Vec<String> = changes
            .into_iter()
            .map(|(keys, cells)| {
                let cells = match cells.len() {
                    1 => format!("cell {}", cells[0]),
                    n => format!("{n} cells, e.g. {}", cells[0]),
                };
                format!(
                    "{} was edited by hand: it does not describe the runs it records, whose own records (run.toml) are read instead: {} ({cells}; cells.toml's value -> the runs')",
                    path.display(),
                    keys.join(", "),
                )
            })
            .collect();
        if !runless.is_empty() {
            edits.push(format!(
                "{} disagrees with itself (edited by hand?) for cells whose folders hold no run to read instead: {}",
                path.display(),
                runless.join(", ")
            ));
        }
        Ok(Some(CheckedRecord { record, edits }))
    }
}

/// A run folder as its files describe it: its config, its record (`run.toml`, or for a run
/// written before sef recorded one, made from the map and start table its checkpoint holds,
/// else from the files its config names) and its identity.
#[derive(Clone, Debug)]
pub struct FolderRun {
    pub config: TrainConfig,
    pub record: RunRecord,
    pub identity: Identity,
}

/// Reads the run in folder `dir` ([`FolderRun`]). A `config.toml` that no longer matches
/// the folder's `run.toml` (edited since the run was trained) is refused.
pub fn of_folder(dir: &Path) -> Result<FolderRun> {
    let config_path = dir.join("config.toml");
    let config = TrainConfig::load(&config_path)?;
    let record = RunRecord::load(dir)?.ok_or_else(|| {
        Error::invalid(
            dir.join(RUN_RECORD).display().to_string(),
            "missing: every run folder sef writes records what made it there, so this folder was not written by this sef, or lost the file",
        )
    })?;
    let identity = record.identity_of(&config);
    if identity.id != record.id {
        return Err(Error::invalid(
            config_path.display().to_string(),
            format!(
                "describes run {} but {} records run {}: one of the two was edited after the run trained (restore it, or retrain the run)",
                identity.id, RUN_RECORD, record.id
            ),
        ));
    }
    Ok(FolderRun {
        config,
        record,
        identity,
    })
}
