//! Evaluating a checkpoint's policies, and drawing them.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::env::{N_ACTIONS, StartSchedule};
use crate::error::{Error, Result};
use crate::losses::Layout;
use crate::rollout::{EpisodeStats, EpisodeSums, run_episode, sample_action};
use crate::train::{Run, stop_requested};

/// Where evaluation episodes start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EvalStarts {
    /// `n` cells drawn uniformly from the evaluation seed (the same for every task).
    Random(usize),
    /// One episode from every free cell.
    EveryCell,
}

/// One task's evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskEval {
    pub task: usize,
    pub episodes: usize,
    pub stats: EpisodeStats,
}

/// The most likely action of a probability row (the lowest index on ties).
pub fn greedy_action(p: &[f32; N_ACTIONS]) -> usize {
    (0..N_ACTIONS).fold(0, |best, a| if p[a] > p[best] { a } else { best })
}

/// Runs each task's policy at the checkpoint's parameters: sampled from π (or greedy) with
/// a generator seeded by `seed`. Episodes are summed as they end and their starts drawn as
/// they begin, so any number of them runs in constant memory. Stops with
/// [`Error::Interrupted`] between episodes once a stop is requested ([`stop_requested`]).
pub fn evaluate(run: &mut Run, starts: EvalStarts, greedy: bool, seed: u64) -> Result<Vec<TaskEval>> {
    let snapshot = run.agent.snapshot(Layout::PerRow)?;
    let schedule = StartSchedule::seeded(&run.map, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(7);
    let rules = run.config.rules();
    let mut out = Vec::new();
    for k in 0..run.map.n_tasks() {
        let pi = &snapshot.pi[k];
        // The same cells for every task.
        let cells: Box<dyn Iterator<Item = usize>> = match starts {
            EvalStarts::Random(n) => Box::new(schedule.start_cells(0, n)),
            EvalStarts::EveryCell => Box::new(0..run.map.cells.len()),
        };
        let mut sums = EpisodeSums::new();
        for s in cells {
            if stop_requested() {
                return Err(Error::Interrupted(format!(
                    "the evaluation stopped at task {k}, episode {}; no results",
                    sums.episodes() + 1
                )));
            }
            let episode = run_episode(&run.map, &rules, k, s, |c| {
                if greedy {
                    greedy_action(&pi[c])
                } else {
                    sample_action(&pi[c], &mut rng)
                }
            });
            sums.add(&episode, &run.fields[k]);
        }
        out.push(TaskEval {
            task: k,
            episodes: sums.episodes(),
            stats: sums.stats(),
        });
    }
    Ok(out)
}
