//! A run's folder: claimed for a fresh run (or moved aside with `--force`), named when none
//! is given, and locked and checked against its checkpoint to resume.

use std::path::{Path, PathBuf};

use super::{Run, checkpoint};
use crate::backend::Backend;
use crate::config::TrainConfig;
use crate::error::{Error, Result};
use crate::files::{FolderLock, check_not_busy, lock_folder, move_aside, resolved, shell_quoted};
use crate::kind::{self, Held, Kind};
use crate::provenance::{Identity, RUN_RECORD, changed_keys};

/// Makes `out` ready for a fresh run and locks it. It must be new, empty or a run's folder
/// ([`kind::check`]: any other kind is refused before anything is written). A folder that
/// holds a run is refused, with the command that continues it (or, for a run stopped before
/// its first checkpoint, that there is nothing to continue), unless `force`, which moves that
/// run aside to `out.old-K` (nothing is deleted) and says where it went.
pub fn claim_fresh_folder(out: &Path, force: bool) -> Result<(FolderLock, Option<PathBuf>)> {
    let found = kind::check(out, Kind::Run)?;
    let resumable = checkpoint::resolve(out).is_ok();
    if found == Held::Nothing || kind::bare(out)? {
        kind::mark(out, Kind::Run)?;
        return Ok((lock_folder(out)?, None));
    }
    if !force {
        // Refused without the lock, which would write its holder into the folder.
        check_not_busy(out)?;
        let what = if resumable {
            format!(
                "holds a run already; continue it with `sef train --resume {}`, or add --force",
                shell_quoted(out)
            )
        } else {
            "holds a run stopped before its first checkpoint, so there is nothing to continue: add --force".to_string()
        };
        return Err(Error::invalid(
            out.display().to_string(),
            format!("{what} to move it aside and start afresh"),
        ));
    }
    // The folder itself, however it is named (`run/`, `.`, a link to it), is moved aside
    // with its lock held; the fresh run makes and locks a new folder in its place.
    let real = resolved(out);
    let lock = lock_folder(&real)?;
    let aside = move_aside(&real)?;
    drop(lock);
    kind::mark(&real, Kind::Run)?;
    Ok((lock_folder(&real)?, Some(aside)))
}

/// The folder of a fresh run when none is named: `artifacts/runs/<map>-<method>-e<E>-s<seed>`.
pub fn default_folder(config: &TrainConfig) -> PathBuf {
    let map = config
        .map
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    PathBuf::from(format!(
        "artifacts/runs/{map}-{}-e{}-s{}",
        config.method, config.rollouts, config.seed
    ))
}

/// A fresh run of `config` ([`Run::new`]) and its folder `out`, claimed and locked once
/// everything is checked ([`claim_fresh_folder`]), with where a run already there was moved
/// (`force`).
pub fn fresh(config: TrainConfig, out: &Path, force: bool) -> Result<(Run, FolderLock, Option<PathBuf>)> {
    let run = Run::new(config)?;
    let (folder, aside) = claim_fresh_folder(out, force)?;
    Ok((run, folder, aside))
}

/// Locks run folder `dir` and loads its run from the latest checkpoint, to train on. The
/// folder's `config.toml` may change what does not change results (`iterations`, never
/// below those completed; `backend`: the CPU backends give the same bits; `checkpoint_every`),
/// and so may `iterations` and `backend` here, after it. An edit of anything else is refused,
/// naming the keys: a run continues only with the settings it was trained with.
pub fn resume(dir: &Path, iterations: Option<usize>, backend: Option<Backend>) -> Result<(Run, FolderLock)> {
    // Refused before the lock, which makes the folder and its lock file: a refused resume
    // leaves nothing behind (a folder of another kind, with no checkpoint, a model export).
    kind::check_continuing(dir, Kind::Run)?;
    let held = match checkpoint::resolve(dir) {
        Ok(held) => held,
        // A run another process has just started has no checkpoint yet: busy. One stopped
        // before its first checkpoint has nothing to continue.
        Err(e) => {
            check_not_busy(dir)?;
            let saved = ["checkpoint", "checkpoint.prev"]
                .iter()
                .any(|c| std::fs::symlink_metadata(dir.join(c)).is_ok());
            if dir.join(RUN_RECORD).is_file() && !saved {
                return Err(Error::invalid(
                    dir.display().to_string(),
                    format!(
                        "holds a run stopped before its first checkpoint: there is nothing to continue; start it afresh with `sef train --config {} --out {} --force`",
                        shell_quoted(&dir.join("config.toml")),
                        shell_quoted(dir)
                    ),
                ));
            }
            return Err(e);
        }
    };
    if !checkpoint::is_training(&held) {
        return Err(Error::invalid(dir.display().to_string(), super::NOT_RESUMABLE));
    }
    let lock = lock_folder(dir)?;
    let run = resume_in(&lock, iterations, backend)?;
    Ok((run, lock))
}

/// [`resume`] from a run folder the caller has locked.
pub fn resume_in(folder: &FolderLock, iterations: Option<usize>, backend: Option<Backend>) -> Result<Run> {
    let dir = folder.path();
    let mut run = checkpoint::load(dir)?;
    let at = format!("{} (checkpoint at iteration {})", dir.display(), run.iteration);
    let trained = run.identity();
    let config_path = dir.join("config.toml");
    let mut config = run.config.clone();
    if config_path.is_file() {
        let on_disk = TrainConfig::load(&config_path)?;
        let edited = Identity::of(
            &on_disk,
            &run.map.hash(),
            run.start_table.as_ref().map(|t| t.text.as_str()),
        );
        let changed = changed_keys(&trained.settings, &edited.settings);
        if !changed.is_empty() {
            return Err(Error::invalid(
                config_path.display().to_string(),
                format!(
                    "edited since the checkpoint of {at}: {}; a run continues only with the settings it was trained with: undo the edit, or train a new run from it (`sef train --config {} --out NEW`)",
                    changed.join(", "),
                    config_path.display()
                ),
            ));
        }
        config.iterations = on_disk.iterations;
        config.backend = on_disk.backend;
        config.checkpoint_every = on_disk.checkpoint_every;
    }
    config.iterations = iterations.unwrap_or(config.iterations);
    config.backend = backend.unwrap_or(config.backend);
    if config.iterations < run.iteration {
        return Err(Error::invalid(
            "iterations",
            format!(
                "{} is fewer than the {} iterations {at} has completed",
                config.iterations, run.iteration
            ),
        ));
    }
    config.validate()?;
    if config.backend != run.config.backend {
        // The networks move to the new backend's device.
        run = checkpoint::load_with(dir, Some(config.backend))?;
    }
    run.config = config;
    Ok(run)
}
