//! Evaluating a checkpoint's policies, and drawing them.

use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::env::{N_ACTIONS, StartSchedule};
use crate::error::Result;
use crate::io::create_dir;
use crate::losses::Layout;
use crate::plot::{Colorbar, GridPanel, heat, save_grids};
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

/// Draws each task policy's most likely action per cell as arrows, coloured by its
/// probability, into `out/policy.png` and `.svg`.
pub fn show_policy(run: &mut Run, out: &Path) -> Result<()> {
    create_dir(out)?;
    let snapshot = run.agent.snapshot(Layout::PerRow)?;
    let panels: Vec<GridPanel> = snapshot
        .pi
        .iter()
        .enumerate()
        .map(|(k, pi)| GridPanel {
            title: format!("task {k}"),
            colors: pi.iter().map(|p| heat(p[greedy_action(p)], 0.0, 1.0)).collect(),
            labels: vec![(run.map.goals[k], k.to_string())],
            arrows: Some(pi.iter().map(greedy_action).collect()),
        })
        .collect();
    let title = format!(
        "{} on {}, iteration {}: most likely action",
        run.config.method, run.map.name, run.iteration
    );
    let bar = Colorbar {
        min: 0.0,
        max: 1.0,
        label: "probability of the drawn action".into(),
    };
    save_grids(&out.join("policy"), &run.map, &title, &panels, 2, Some(&bar))
}
