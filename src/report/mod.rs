//! Reports over finished runs, as one pipeline: find and admit the runs ([`runs`],
//! [`admit`]) → group them ([`groups`]) → summarize ([`summary`]) → sections (learning
//! curves, reference runs, Z maps, Z against the oracle: [`sections`], each returning its
//! files and its part of `report.md`) → write, staged and moved into place. This module only
//! sequences. Reports read run folders (curves, configs, checkpoints); they never reach into
//! training.

pub mod admit;
pub mod figures;
pub mod groups;
pub mod lines;
pub mod reference;
pub mod runs;
pub mod sections;
pub mod stats;
pub mod summary;
pub mod zmaps;
pub mod zstats;

use std::fmt::Write as _;
use std::path::Path;

use crate::env::Map;
use crate::error::{Error, Result, read_text};
use crate::files::{Staged, create_dir, write_atomic};
use crate::kind::{self, Held, Kind};
use crate::stop::Stop;
pub use groups::{Groups, group};
pub use runs::{Found, Metric, RunData, find_runs, load_run};
use sections::{Context, Section};
pub use summary::{SummaryRow, summarize};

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

/// Writes the whole report into `out`, a folder its caller has checked may hold it
/// ([`crate::kind`]; a new one becomes a report's folder); returns the files written. Every file is written into a folder staged inside `out` and moved into place at the end
/// (each move atomic, all within milliseconds), so a report stopped or killed while it draws
/// leaves the previous report whole, not a mix of old and new files.
pub fn write_report(runs: &[RunData], out: &Path, opts: &ReportOptions, stop: &Stop) -> Result<Vec<String>> {
    // A new folder becomes a report's: its record is staged with the files and lands first.
    let record = kind::held(out)? == Held::Nothing;
    create_dir(out)?;
    // What a killed report left in its folder goes first.
    crate::files::remove_stale_temporaries(out, None);
    let staged = Staged::beside(&out.join("report"))?;
    if record {
        kind::mark(staged.path(), Kind::Report)?;
    }
    let files = write_report_into(runs, staged.path(), opts, stop)?;
    remove_stale(out, &files)?;
    if record {
        let to = out.join(kind::RECORD);
        std::fs::rename(staged.path().join(kind::RECORD), &to).map_err(|e| Error::io(&to, e))?;
    }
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

/// Removes from `out` the files of the reference section that this report does not write
/// (its reference file gone, or another variant list), so none stays behind looking current.
/// Only that section's own names: a report may be written into a folder of other files.
fn remove_stale(out: &Path, written: &[String]) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(out) else {
        return Ok(());
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let returns = Path::new(&name)
            .file_stem()
            .and_then(|s| s.to_str())
            .is_some_and(|stem| stem == "returns" || stem.starts_with("returns_"));
        let figure = returns && (name.ends_with(".png") || name.ends_with(".svg"));
        let png = Path::new(&name).with_extension("png").display().to_string();
        if (figure || name == "reference.csv") && !written.contains(&name) && !written.contains(&png) {
            std::fs::remove_file(entry.path()).map_err(|e| Error::io(&entry.path(), e))?;
        }
    }
    Ok(())
}

/// The pipeline, into the staging folder `out`: the groups and their summary, then each
/// section in report.md's order, then report.md.
fn write_report_into(runs: &[RunData], out: &Path, opts: &ReportOptions, stop: &Stop) -> Result<Vec<String>> {
    let groups = group(runs);
    let rows = summarize(&groups, opts.threshold);
    let map = run_map(&runs[0])?;
    let mut variants: Vec<Option<String>> = runs.iter().map(|r| r.variant.clone()).collect();
    variants.sort();
    variants.dedup();
    let ctx = Context {
        runs,
        groups: &groups,
        variants: &variants,
        map: &map,
        opts,
        out,
        stop,
    };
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
    // The summary's files are listed first, as they always were; its text follows the curves.
    let summary = summary::section(&rows, opts.threshold, out)?;
    let mut files = summary.files;
    let mut sections = vec![
        sections::curves::section(&ctx)?,
        Section {
            files: Vec::new(),
            md: summary.md,
        },
    ];
    if let Some(r) = &opts.reference {
        sections.push(sections::reference::section(&ctx, r)?);
    }
    for v in &variants {
        if let Some(z) = sections::ZRuns::of(&ctx, v) {
            sections.push(sections::zmaps::section(&ctx, &z)?);
            sections.push(sections::zoracle::section(&ctx, &z)?);
        }
    }
    for s in sections {
        md.push_str(&s.md);
        files.extend(s.files);
    }
    if let Some(cfg) = &opts.config_text {
        writeln!(md, "## Configuration\n\n```toml\n{}\n```\n", cfg.trim_end()).unwrap();
    }
    if let Some(settings) = &opts.settings_text {
        writeln!(md, "## The runs' settings\n\nWhat every run of each variant was trained with, as the runs' own records (run.toml) give it, resolved (map and start table by content hash); the cells' own method, E and seed aside.\n\n```toml\n{}\n```\n", settings.trim_end()).unwrap();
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
