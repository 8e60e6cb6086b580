//! What a folder sef writes holds: a run, an experiment, a report, a model export, a run's
//! checkpoint or pictures. Each folder says so in a record written before anything else in
//! it ([`RECORD`]; a checkpoint's is its `meta.json`, written with it in one move), and
//! every command checks the folder it would write into first ([`claim`], [`check`]): a new
//! or empty folder, or one of the kind it writes; any other kind is refused, naming the
//! kind found and what to do, before anything is written. Nothing new goes inside a folder
//! sef wrote, but an experiment's own cells. Folders written before sef kept the record are
//! recognised by files only sef writes together (`cells.toml` with `experiment.toml`, a
//! checkpoint's `meta.json` with `nets/`, `run.toml` with `config.toml`, a report.md with
//! sef's heading); any other folder with files in it is not sef's, and is refused.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::curves::{CurveRow, Table};
use crate::error::{Error, Result};
use crate::files::{create_dir, is_bookkeeping, resolved, shell_quoted, write_atomic};

/// The kinds of folder sef writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// A training run (`sef train`, `sef.train`, an experiment's cells).
    Run,
    /// An experiment: its records, its cells' runs and its report (`sef experiment`).
    Experiment,
    /// A report of runs written elsewhere (`sef report --out`).
    Report,
    /// A run's networks without optimizer state (`sef export`).
    Export,
    /// A run's checkpoint (inside its run folder).
    Checkpoint,
    /// Map or policy pictures (`sef map show`, `sef show-policy`).
    Pictures,
}

/// The record of a folder's kind.
pub const RECORD: &str = ".sef-folder";

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Record {
    kind: Kind,
}

impl Kind {
    /// The kind in words, with its article.
    pub fn what(self) -> &'static str {
        match self {
            Kind::Run => "a training run",
            Kind::Experiment => "an experiment",
            Kind::Report => "a report",
            Kind::Export => "a model export",
            Kind::Checkpoint => "a run's checkpoint",
            Kind::Pictures => "pictures of maps or policies",
        }
    }

    /// What a user does with folder `dir` of this kind, instead of writing another kind there.
    fn use_it(self, dir: &Path) -> String {
        let d = shell_quoted(dir);
        match self {
            Kind::Run => format!("continue it with `sef train --resume {d}`, or report it with `sef report {d}`"),
            Kind::Experiment => format!(
                "rerun it with `sef experiment {} --out {d}`, or report it with `sef report {d}`",
                shell_quoted(&dir.join("experiment.toml"))
            ),
            Kind::Export => format!("it evaluates (`sef eval --checkpoint {d}`) but cannot resume training"),
            Kind::Checkpoint => format!(
                "it belongs to the run folder above it ({}), whose next save replaces it",
                shell_quoted(resolved(dir).parent().unwrap_or(Path::new("/")))
            ),
            Kind::Report => format!("its folder takes only a report (`sef report RUNS --out {d}`)"),
            Kind::Pictures => "its folder takes only pictures (`sef map show`, `sef show-policy`)".into(),
        }
    }

    /// Why a new folder may not go inside one of this kind.
    fn holds(self) -> &'static str {
        match self {
            Kind::Experiment => "whose runs are its cells, trained by `sef experiment`, and which holds nothing else",
            Kind::Run => "whose checkpoints and tables sef replaces and reads as the run's",
            _ => "which holds only what sef writes there",
        }
    }
}

/// What a folder holds, as [`held`] finds it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Held {
    /// No folder, or one with nothing in it but sef's locks and temporaries.
    Nothing,
    /// A folder of this kind (by its record, or by its files for a folder from before).
    Is(Kind),
    /// Files sef did not write (one named).
    Foreign(String),
}

/// What folder `dir` holds. A record that cannot be read is an error naming it.
pub fn held(dir: &Path) -> Result<Held> {
    if !dir.is_dir() {
        return Ok(Held::Nothing);
    }
    if let Some(kind) = recorded(dir)? {
        return Ok(Held::Is(kind));
    }
    let entries = entries(dir)?;
    if entries.iter().all(|e| is_bookkeeping(e)) {
        return Ok(Held::Nothing);
    }
    if let Some(kind) = recognised(dir) {
        return Ok(Held::Is(kind));
    }
    let first = entries.into_iter().find(|e| !is_bookkeeping(e)).expect("an entry");
    Ok(Held::Foreign(first))
}

fn entries(dir: &Path) -> Result<Vec<String>> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    Ok(names)
}

/// The kind `dir`'s record states, if it has one.
fn recorded(dir: &Path) -> Result<Option<Kind>> {
    let path = dir.join(RECORD);
    if !path.is_file() {
        return Ok(None);
    }
    let bad = "bad folder record (what this folder holds, which sef writes first and checks before it writes here: restore it, or remove it if the folder is yours)";
    let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
    let text =
        String::from_utf8(bytes).map_err(|_| Error::invalid(path.display().to_string(), format!("{bad}: not text")))?;
    let record: Record = toml::from_str(&text).map_err(|e| Error::toml(&path.display().to_string(), bad, &text, &e))?;
    Ok(Some(record.kind))
}

/// The kind of an unrecorded folder by the files only sef writes, in pairs so that one
/// file of a common name (a `meta.json` of another tool's, in a folder around) makes no sef
/// folder: an experiment's `cells.toml` and `experiment.toml`, a checkpoint's `meta.json`
/// and `nets/`, a run's `checkpoint/` (an export: without optimizer state or curves beside
/// it) or its `run.toml` and `config.toml`, a report's `report.md` with sef's heading.
fn recognised(dir: &Path) -> Option<Kind> {
    let file = |name: &str| dir.join(name).is_file();
    let checkpoint = |d: &Path| d.join("meta.json").is_file() && d.join("nets").is_dir();
    if file(crate::provenance::EXPERIMENT_RECORD) && file("experiment.toml") {
        Some(Kind::Experiment)
    } else if checkpoint(dir) {
        Some(Kind::Checkpoint)
    } else if checkpoint(&dir.join("checkpoint")) {
        // A run writes its curves before its first checkpoint; an export keeps them inside.
        let export = !dir.join("checkpoint/optim").exists() && !file(<CurveRow<f32> as Table>::FILE);
        Some(if export { Kind::Export } else { Kind::Run })
    } else if file(crate::provenance::RUN_RECORD) && file("config.toml") {
        Some(Kind::Run)
    } else if sef_report(&dir.join("report.md")) {
        Some(Kind::Report)
    } else {
        None
    }
}

/// Whether `path` is a report.md sef wrote: its third line names sef and the map.
fn sef_report(path: &Path) -> bool {
    let Ok(text) = std::fs::read_to_string(path) else {
        return false;
    };
    text.lines()
        .nth(2)
        .is_some_and(|l| l.starts_with("sef ") && l.contains(" · map `"))
}

/// The nearest folder around `dir` (its links and `..` resolved) that sef wrote, and its
/// kind; an unreadable record there is an error naming it.
fn around(dir: &Path) -> Result<Option<(PathBuf, Kind)>> {
    let real = resolved(dir);
    for a in real.ancestors().skip(1) {
        if let Some(kind) = recorded(a)?.or_else(|| recognised(a)) {
            return Ok(Some((a.to_path_buf(), kind)));
        }
    }
    Ok(None)
}

/// Who writes a kind into a folder, for [`check_as`].
#[derive(Clone, Copy, PartialEq, Eq)]
enum Writer {
    /// A command making something new: the folder around must allow it too.
    Command,
    /// An experiment making one of its cells.
    Cell,
    /// A run continuing in its own folder, wherever that is.
    Continuing,
}

/// Checks that `kind` may be written into `dir`, writing nothing: `dir` is missing, holds
/// nothing or holds `kind`, and (but for a run continuing in its folder) is inside no folder
/// sef wrote, but for an experiment's own cell. Returns what `dir` holds.
fn check_as(dir: &Path, kind: Kind, writer: Writer) -> Result<Held> {
    if dir.is_file() {
        // create_dir's message: a file where a folder is to be made.
        create_dir(dir)?;
    }
    if let Ok(target) = std::fs::read_link(dir) {
        if !dir.exists() {
            return Err(Error::invalid(
                dir.display().to_string(),
                format!(
                    "is a link to {}, which does not exist: remove the link, or name another folder",
                    target.display()
                ),
            ));
        }
        if writer == Writer::Cell {
            return Err(Error::invalid(
                dir.display().to_string(),
                format!(
                    "is a link (to {}): an experiment's cells are folders of its own; remove the link",
                    target.display()
                ),
            ));
        }
    }
    let found = held(dir)?;
    match &found {
        Held::Is(k) if *k == kind => {}
        Held::Is(k) => return Err(another_kind(dir, *k, kind)),
        // Inside a folder sef wrote, that is what to say (a checkpoint's `nets/`).
        Held::Foreign(name) if writer == Writer::Continuing || around(dir)?.is_none() => {
            return Err(not_sefs(dir, name, kind));
        }
        Held::Foreign(_) | Held::Nothing => {}
    }
    if writer == Writer::Continuing {
        return Ok(found);
    }
    if let Some((outer, k)) = around(dir)? {
        let own_cell = writer == Writer::Cell
            && k == Kind::Experiment
            && kind == Kind::Run
            && resolved(dir).parent() == Some(outer.as_path());
        if !own_cell {
            return Err(Error::invalid(
                dir.display().to_string(),
                format!(
                    "is inside {} ({}), {}: choose a folder outside it for {}",
                    outer.display(),
                    k.what(),
                    k.holds(),
                    kind.what()
                ),
            ));
        }
    }
    if let Held::Foreign(name) = &found {
        return Err(not_sefs(dir, name, kind));
    }
    Ok(found)
}

/// The refusal of folder `dir`, which holds `found`, for a command that writes `kind`.
fn another_kind(dir: &Path, found: Kind, kind: Kind) -> Error {
    Error::invalid(
        dir.display().to_string(),
        format!(
            "holds {}, not {}: {}; choose another folder for {}",
            found.what(),
            kind.what(),
            found.use_it(dir),
            kind.what()
        ),
    )
}

/// The refusal of folder `dir`, which holds files sef did not write (`name` one of them).
fn not_sefs(dir: &Path, name: &str, kind: Kind) -> Error {
    Error::invalid(
        dir.display().to_string(),
        format!(
            "holds files sef did not write (e.g. `{name}`); sef writes {} only into a new or empty folder or one of that kind: choose another folder",
            kind.what()
        ),
    )
}

/// Whether a report may go into `dir`, one of the folders it reports on: a run's, an
/// experiment's or a report's folder, or a plain folder that holds only folders (of runs):
/// none of its files could be replaced or removed by the report. Like any other, it is not
/// inside a folder sef wrote, unless it is an experiment's cell.
pub fn check_report_input(dir: &Path) -> Result<()> {
    let found = held(dir)?;
    match &found {
        Held::Is(Kind::Run | Kind::Experiment | Kind::Report) | Held::Nothing => {}
        Held::Foreign(_) => {
            let file = entries(dir)?
                .into_iter()
                .find(|e| !is_bookkeeping(e) && !dir.join(e).is_dir());
            if let Some(file) = file {
                return Err(not_sefs(dir, &file, Kind::Report));
            }
        }
        Held::Is(k) => return Err(another_kind(dir, *k, Kind::Report)),
    }
    match around(dir)? {
        Some((outer, Kind::Experiment)) if found == Held::Is(Kind::Run) && resolved(dir).parent() == Some(&outer) => {
            Ok(())
        }
        Some((outer, k)) => Err(Error::invalid(
            dir.display().to_string(),
            format!(
                "is inside {} ({}), {}: write the report elsewhere (--out)",
                outer.display(),
                k.what(),
                k.holds()
            ),
        )),
        None => Ok(()),
    }
}

/// Whether run folder `dir` holds nothing but its record (and sef's locks and temporaries):
/// a run that wrote nothing yet.
pub fn bare(dir: &Path) -> Result<bool> {
    Ok(entries(dir)?.iter().all(|e| e == RECORD || is_bookkeeping(e)))
}

/// Whether a command may write something new of `kind` into `dir` ([`check_as`]), writing
/// nothing; what `dir` holds.
pub fn check(dir: &Path, kind: Kind) -> Result<Held> {
    check_as(dir, kind, Writer::Command)
}

/// [`check`] for a run continuing in its folder `dir`: only `dir`'s own kind counts.
pub fn check_continuing(dir: &Path, kind: Kind) -> Result<Held> {
    check_as(dir, kind, Writer::Continuing)
}

/// Makes `dir` a folder of `kind` for a command that writes one: checked ([`check`]), then
/// made (if missing) and its record written, before anything else goes into it. Returns
/// what it held before.
pub fn claim(dir: &Path, kind: Kind) -> Result<Held> {
    let found = check(dir, kind)?;
    mark(dir, kind)?;
    Ok(found)
}

/// [`check`] of a cell's run folder for the experiment around it.
pub fn check_cell(dir: &Path) -> Result<Held> {
    check_as(dir, Kind::Run, Writer::Cell)
}

/// [`claim`] of a cell's run folder by the experiment around it.
pub fn claim_cell(dir: &Path) -> Result<Held> {
    let found = check_cell(dir)?;
    mark(dir, Kind::Run)?;
    Ok(found)
}

/// Makes folder `dir` (if missing) and records that it holds `kind` (if it does not yet say
/// so): for a folder checked already, or one being staged.
pub fn mark(dir: &Path, kind: Kind) -> Result<()> {
    create_dir(dir)?;
    if recorded(dir)? == Some(kind) {
        return Ok(());
    }
    let text = format!(
        "# What this folder holds, written by sef before anything else here: sef commands check it before they write.\n{}",
        toml::to_string(&Record { kind }).expect("records serialize")
    );
    write_atomic(&dir.join(RECORD), text.as_bytes())
}
