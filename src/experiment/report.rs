//! The report of an experiment folder: its record and `experiment.toml` read for the report's
//! options, what disagrees between them named, then [`crate::report`]'s pipeline.

use std::path::{Path, PathBuf};

use super::config::ReportConfig;
use super::folder::read_held;
use super::grid::Cell;
use crate::error::{Result, read_text};
use crate::kind::{self, Kind};
use crate::provenance::{CheckedRecord, ExperimentRecord, Identity, changed_keys};
use crate::report::{ReportOptions, find_runs, write_report};
use crate::stop::Stop;

/// A report written: its files (in `out`) and its warnings (also at the top of report.md).
#[derive(Debug)]
pub struct Report {
    pub files: Vec<String>,
    pub warnings: Vec<String>,
}

/// The report of an experiment folder (and any more folders, e.g. other shards'), into one
/// of them (its own report: [`kind::check_report_input`]) or into a folder of reports
/// ([`Kind::Report`]: new, empty or an earlier report's; any other kind is refused before
/// anything is read or written).
pub fn report(dirs: &[PathBuf], out: &Path, stop: &Stop) -> Result<Report> {
    let own = |d: &PathBuf| d == out || std::fs::canonicalize(d).ok() == std::fs::canonicalize(out).ok();
    let into_input = out.is_dir() && dirs.iter().any(own);
    if into_input {
        kind::check_report_input(out)?;
    } else {
        kind::check(out, Kind::Report)?;
    }
    let mut found = find_runs(dirs, stop)?;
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
        if let Some(CheckedRecord { record, .. }) = ExperimentRecord::load_checked(d)? {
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
        files: write_report(&found.runs, out, &opts, stop)?,
        warnings: found.warnings,
    })
}

/// Where folder `dir`'s `experiment.toml` does not describe what its record (read as its
/// runs have it) holds, edited by hand: any variant's resolved settings (the runs' are the
/// truth), and its name, iterations or grid (the two records' word against each other).
fn held_disagrees(dir: &Path, record: &ExperimentRecord) -> Vec<String> {
    let path = dir.join("experiment.toml");
    let held = match read_held(&path) {
        Ok(Some(held)) => held,
        Ok(None) => return Vec::new(),
        Err(e) => return vec![format!("{e}")],
    };
    let mut records = Vec::new();
    if held.name != record.name {
        records.push(format!("name: {} -> {}", record.name, held.name));
    }
    if held.iterations != record.iterations {
        records.push(format!("iterations: {} -> {}", record.iterations, held.iterations));
    }
    let grid: Vec<String> = held.cells().iter().map(Cell::name).collect();
    if grid != record.grid {
        records.push("the grid".to_string());
    }
    let mut settings = Vec::new();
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
            settings.push(format!("the settings of variant `{key}` (they no longer resolve)"));
            continue;
        };
        let table_hash = recorded.get("start_table").and_then(|v| v.as_str());
        let mut resolved = Identity::with_table_hash(&config, &record.map_hash, table_hash).settings;
        for k in crate::provenance::CELL_KEYS {
            resolved.remove(k);
        }
        settings.extend(changed_keys(recorded, &resolved));
    }
    let mut warnings = Vec::new();
    if !settings.is_empty() {
        warnings.push(format!(
            "{} does not describe the runs it holds ({}; the runs' value -> experiment.toml's): edited by hand? report.md quotes both; the runs' settings are those of their own records",
            path.display(),
            settings.join(", ")
        ));
    }
    if !records.is_empty() {
        warnings.push(format!(
            "{} and {} disagree ({}; cells.toml's value -> experiment.toml's): one of them was edited by hand",
            path.display(),
            dir.join(crate::provenance::EXPERIMENT_RECORD).display(),
            records.join(", ")
        ));
    }
    warnings
}
