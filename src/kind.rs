//! What a folder sef writes holds: a run, an experiment, a report, a model export, a run's
//! checkpoint or pictures. Each folder says so in a record written before anything else in
//! it ([`RECORD`]; a checkpoint's is its `meta.json`, written with it in one move), and
//! every command checks the folder it would write into first ([`claim`], [`check`]): a new
//! or empty folder, or one of the kind it writes; any other kind is refused, naming the
//! kind found and what to do, before anything is written. Folders written before sef kept
//! the record are recognised by their files.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::curves::{CurveRow, Table};
use crate::error::{Error, Result, read_text};
use crate::files::{create_dir, shell_quoted, write_atomic};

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
                shell_quoted(dir.parent().unwrap_or(Path::new(".")))
            ),
            Kind::Report => format!("its folder takes only a report (`sef report RUNS --out {d}`)"),
            Kind::Pictures => "its folder takes only pictures (`sef map show`, `sef show-policy`)".into(),
        }
    }

    /// What a folder of this kind may hold besides its own files ([`Kind::may_hold`]).
    fn holds(self) -> &'static str {
        match self {
            Kind::Run | Kind::Report => "besides its own files only reports, pictures and model exports",
            Kind::Experiment => {
                "besides its own cells (trained by `sef experiment`) only reports, pictures and model exports"
            }
            Kind::Checkpoint | Kind::Export | Kind::Pictures => "nothing but its own files",
        }
    }

    /// Whether a folder of this kind may hold a new folder of kind `child` made by a command:
    /// a report, pictures or an export may sit in a run's, an experiment's or a report's
    /// folder (no run reads them); a run or an experiment only in a plain folder (an
    /// experiment's cells are made by the experiment: [`claim_cell`]); nothing goes into a
    /// checkpoint, an export or a pictures folder, which sef replaces or checks whole.
    fn may_hold(self, child: Kind) -> bool {
        matches!(self, Kind::Run | Kind::Experiment | Kind::Report)
            && matches!(child, Kind::Report | Kind::Pictures | Kind::Export)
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

/// Whether `name` is one of sef's own bookkeeping files (locks, temporaries), which do not
/// make a folder hold anything.
fn bookkeeping(name: &str) -> bool {
    name.starts_with(".sef.") || name.starts_with(".tmp-")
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
    if entries.iter().all(|e| bookkeeping(e)) {
        return Ok(Held::Nothing);
    }
    if let Some(kind) = recognised(dir, &entries) {
        return Ok(Held::Is(kind));
    }
    let first = entries.into_iter().find(|e| !bookkeeping(e)).expect("an entry");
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
    let text = read_text(&path)?;
    let record: Record = toml::from_str(&text).map_err(|e| {
        Error::toml(
            &path.display().to_string(),
            "bad folder record (what this folder holds)",
            &text,
            &e,
        )
    })?;
    Ok(Some(record.kind))
}

/// The kind of an unrecorded folder that the files of one sef writes: the record files of
/// experiments, checkpoints and runs first (they are certain), then a report's and pictures'.
fn recognised(dir: &Path, entries: &[String]) -> Option<Kind> {
    let has = |name: &str| entries.iter().any(|e| e == name);
    if let Some(kind) = strongly_recognised(dir) {
        return Some(kind);
    }
    if has("report.md") || has("summary.csv") {
        return Some(Kind::Report);
    }
    let picture = |e: &String| e.ends_with(".png") || e.ends_with(".svg") || bookkeeping(e);
    entries.iter().all(picture).then_some(Kind::Pictures)
}

/// The kind of an unrecorded folder by the files only sef's runs, experiments, checkpoints
/// and exports hold: what a folder around another one is checked by (a `report.md` may be
/// anybody's).
fn strongly_recognised(dir: &Path) -> Option<Kind> {
    let file = |name: &str| dir.join(name).is_file();
    if file(crate::provenance::EXPERIMENT_RECORD) {
        Some(Kind::Experiment)
    } else if file("meta.json") {
        Some(Kind::Checkpoint)
    } else if dir.join("checkpoint/meta.json").is_file()
        && !dir.join("checkpoint/optim").exists()
        && !file(<CurveRow<f32> as Table>::FILE)
    {
        // A checkpoint without optimizer state, and no curves beside it (a run writes them
        // before its first checkpoint).
        Some(Kind::Export)
    } else if file(crate::provenance::RUN_RECORD) || file("config.toml") || dir.join("checkpoint").is_dir() {
        Some(Kind::Run)
    } else {
        None
    }
}

/// The nearest folder around `dir` that sef wrote, and its kind.
fn around(dir: &Path) -> Option<(PathBuf, Kind)> {
    let absolute = std::path::absolute(dir).ok()?;
    absolute.ancestors().skip(1).find_map(|a| {
        let kind = recorded(a).ok().flatten().or_else(|| strongly_recognised(a))?;
        Some((a.to_path_buf(), kind))
    })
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
/// nothing or holds `kind`, and (but for a run continuing) the folder around it allows a
/// `kind` there ([`Kind::may_hold`]). Returns what `dir` holds.
fn check_as(dir: &Path, kind: Kind, writer: Writer) -> Result<Held> {
    if dir.is_file() {
        // create_dir's message: a file where a folder is to be made.
        create_dir(dir)?;
    }
    let d = dir.display();
    let found = held(dir)?;
    match &found {
        Held::Is(k) if *k == kind => {}
        Held::Is(k) => {
            return Err(Error::invalid(
                d.to_string(),
                format!(
                    "holds {}, not {}: {}; choose another folder for {}",
                    k.what(),
                    kind.what(),
                    k.use_it(dir),
                    kind.what()
                ),
            ));
        }
        Held::Foreign(name) => {
            return Err(Error::invalid(
                d.to_string(),
                format!(
                    "holds files sef did not write (e.g. `{name}`); sef writes {} only into a new or empty folder or one of that kind: choose another folder",
                    kind.what()
                ),
            ));
        }
        Held::Nothing => {}
    }
    if writer == Writer::Continuing {
        return Ok(found);
    }
    if let Some((outer, k)) = around(dir) {
        let cell = writer == Writer::Cell && k == Kind::Experiment && kind == Kind::Run;
        if !(k.may_hold(kind) || cell) {
            return Err(Error::invalid(
                d.to_string(),
                format!(
                    "is inside {} ({}), which holds {}: choose a folder outside it for {}",
                    outer.display(),
                    k.what(),
                    k.holds(),
                    kind.what()
                ),
            ));
        }
    }
    Ok(found)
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

/// [`claim`] of a cell's run folder by the experiment around it.
pub fn claim_cell(dir: &Path) -> Result<Held> {
    let found = check_as(dir, Kind::Run, Writer::Cell)?;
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
