//! Evaluating a checkpoint's policies, and drawing them.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::env::{N_ACTIONS, StartSchedule};
use crate::error::Result;
use crate::losses::Layout;
use crate::rollout::{EpisodeStats, run_episode, sample_action};
use crate::train::Run;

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
/// a generator seeded by `seed`.
pub fn evaluate(run: &mut Run, starts: EvalStarts, greedy: bool, seed: u64) -> Result<Vec<TaskEval>> {
    let snapshot = run.agent.snapshot(Layout::PerRow)?;
    let cells: Vec<usize> = match starts {
        EvalStarts::Random(n) => StartSchedule::seeded(&run.map, seed).starts(0, n),
        EvalStarts::EveryCell => (0..run.map.cells.len()).collect(),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(7);
    let rules = run.config.rules();
    let mut out = Vec::new();
    for k in 0..run.map.n_tasks() {
        let pi = &snapshot.pi[k];
        let episodes: Vec<_> = cells
            .iter()
            .map(|&s| {
                run_episode(&run.map, &rules, k, s, |c| {
                    if greedy {
                        greedy_action(&pi[c])
                    } else {
                        sample_action(&pi[c], &mut rng)
                    }
                })
            })
            .collect();
        out.push(TaskEval {
            task: k,
            episodes: episodes.len(),
            stats: EpisodeStats::of(&episodes, &run.fields[k]),
        });
    }
    Ok(out)
}
