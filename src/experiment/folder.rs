//! An experiment's folder bound to its settings: the records it holds (`cells.toml`,
//! `experiment.toml`), checked and extended under a lock, and moved aside whole.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::config::ExperimentConfig;
use super::grid::Cell;
use crate::env::Map;
use crate::error::{Error, Result, read_text};
use crate::files::{CELLS_LOCK, create_dir, lock_file, lock_folder, normalize, relative_to, write_atomic};
use crate::kind::{self, Kind};
use crate::provenance::{EXPERIMENT_RECORD, ExperimentRecord, Identity, changed_keys};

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
    // The folder, and every cell's folder, may take what they will hold, before the records
    // claim the cells.
    kind::check(out, Kind::Experiment)?;
    for cell in cfg.cells() {
        kind::check_cell(&out.join(cell.name()))?;
    }
    let new = record(cfg)?;
    create_dir(out)?;
    let _lock = lock_file(&out.join(CELLS_LOCK))?;
    let old = match ExperimentRecord::load_checked(out)? {
        Some(checked) if !checked.edits.is_empty() => {
            return Err(Error::invalid(
                out.display().to_string(),
                format!(
                    "{}; undo the edit before running into this folder, or add --force to move it aside and start afresh",
                    checked.edits.join("; ")
                ),
            ));
        }
        checked => checked.map(|c| c.record),
    };
    let exp_path = out.join("experiment.toml");
    let folder = out.display();
    // The folder's two records are written together; where they disagree on what no run
    // can tell (the name, the iterations, the grid), one was edited by hand.
    if let (Some(record), Some(held)) = (&old, read_held(&exp_path)?) {
        let grid: Vec<String> = held.cells().iter().map(Cell::name).collect();
        let mut differ = Vec::new();
        if held.name != record.name {
            differ.push(format!("name: {} -> {}", record.name, held.name));
        }
        if held.iterations != record.iterations {
            differ.push(format!("iterations: {} -> {}", record.iterations, held.iterations));
        }
        if !record.grid.is_empty() && grid != record.grid {
            differ.push("the grid".to_string());
        }
        if !differ.is_empty() {
            return Err(Error::invalid(
                folder.to_string(),
                format!(
                    "its {} and {} disagree ({}; cells.toml's value -> experiment.toml's): one of them was edited by hand; restore it before running into this folder, or add --force to move it aside and start afresh",
                    "experiment.toml",
                    EXPERIMENT_RECORD,
                    differ.join(", ")
                ),
            ));
        }
    }
    let Some(mut merged) = old else {
        kind::mark(out, Kind::Experiment)?;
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
            "holds experiment `{}` (its cells.toml says) on map {} (hash {}, {}), not `{}` on map {} (hash {}, {})",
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
            "iterations: {} -> {}: its cells.toml records runs trained to {}, and a folder never holds shorter ones",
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
        kind::mark(out, Kind::Experiment)?;
        write_atomic(&exp_path, held_text(&union, out).as_bytes())?;
        write_atomic(&out.join(EXPERIMENT_RECORD), merged.to_toml().as_bytes())?;
    }
    Ok(())
}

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
/// records' lock and every cell's are taken first, and held while it moves. A folder of
/// another kind is refused ([`kind::check`]): `--force` moves only an experiment.
pub fn move_aside(out: &Path) -> Result<PathBuf> {
    kind::check(out, Kind::Experiment)?;
    // The folder itself, however it is named (`exp/`, `.`, a link to it).
    let out = &crate::files::resolved(out);
    let _records = lock_file(&out.join(CELLS_LOCK))?;
    let mut cells = Vec::new();
    for entry in std::fs::read_dir(out).map_err(|e| Error::io(out, e))?.flatten() {
        if entry.path().join(crate::files::LOCK_FILE).is_file() {
            cells.push(lock_folder(&entry.path())?);
        }
    }
    crate::files::move_aside(out)
}

/// The experiment config a folder holds (`experiment.toml`), if any, as written.
pub fn read_held(path: &Path) -> Result<Option<ExperimentConfig>> {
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
