//! Running an experiment: its pending cells, `jobs` at a time on pools of their own, each in
//! its run folder under that folder's lock (so shards share one folder), until done or
//! stopped.

use std::collections::VecDeque;
use std::path::Path;
use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressStyle};

use super::config::ExperimentConfig;
use super::folder::bind;
use super::grid::{Cell, Shard};
use crate::error::{Error, Result};
use crate::files::lock_folder;
use crate::provenance::{Identity, changed_keys};
use crate::stop::Stop;
use crate::train::{Run, checkpoint};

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
pub fn run(cfg: &ExperimentConfig, out: &Path, jobs: usize, shard: Shard, progress: bool, stop: &Stop) -> Result<Ran> {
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
                        if stop.requested() {
                            break;
                        }
                        let Some(cell) = queue.lock().expect("queue").pop_front() else {
                            break;
                        };
                        let dir = out.join(cell.name());
                        match run_cell(cfg, &cell, &dir, &bar, stop) {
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
    if stop.requested() {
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
fn run_cell(cfg: &ExperimentConfig, cell: &Cell, dir: &Path, bar: &ProgressBar, stop: &Stop) -> Result<()> {
    crate::kind::claim_cell(dir)?;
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
    run.train_in(&folder, stop, &mut |_run, _log| bar.inc(1))
}
