//! Exact ground truth (spec §3): BFS distance fields, optimal actions, redundant steps.

use super::map::{Map, N_ACTIONS, next_cell};

/// Shortest number of moves from every free cell to one task's goal, under the move rule of
/// [`next_cell`] ([`Map::distances_to`]).
#[derive(Clone, Debug)]
pub struct DistanceField {
    dist: Vec<Option<u32>>,
}

impl DistanceField {
    pub fn new(map: &Map, task: usize) -> Self {
        DistanceField {
            dist: map.distances_to(map.goals[task]),
        }
    }

    /// Distance of free cell `cell`, None when the goal cannot be reached from it.
    pub fn get(&self, cell: usize) -> Option<u32> {
        self.dist[cell]
    }

    /// Distance of a cell of a validated map (every cell reaches every goal).
    pub fn at(&self, cell: usize) -> u32 {
        self.dist[cell].expect("validated maps reach every goal from every cell")
    }

    /// The mean distance over the free cells: of a start drawn uniformly, the fewest moves to
    /// the goal. Summed in 64 bits: a 3000 × 3000 open map's distances add up to ~1.8e10.
    pub fn mean(&self) -> f64 {
        let total: u64 = (0..self.dist.len()).map(|c| u64::from(self.at(c))).sum();
        total as f64 / self.dist.len() as f64
    }

    /// Bitmask of the optimal actions at `cell`: those minimising `1 + d(next)`.
    /// Away from the goal these are the moves that bring d down by one; on the goal cell
    /// (an episode may start there) they are the blocked moves, which end it in one action.
    pub fn optimal_actions(&self, map: &Map, cell: usize) -> u8 {
        let cost = |a| self.at(next_cell(map, cell, a));
        let best = (0..N_ACTIONS).map(cost).min().expect("8 actions");
        (0..N_ACTIONS)
            .filter(|&a| cost(a) == best)
            .fold(0u8, |m, a| m | (1 << a))
    }
}

/// Distance fields of every task of a map.
pub fn distance_fields(map: &Map) -> Vec<DistanceField> {
    (0..map.n_tasks()).map(|k| DistanceField::new(map, k)).collect()
}

/// Redundant steps of one episode, our definition: actions taken + remaining distance at
/// the end - distance from the start (0 for an optimal episode, but 1 for one started on its
/// own goal, which one action ends: spec §9.4b). `states` holds s_0..s_n.
pub fn redundant_steps(field: &DistanceField, states: &[usize]) -> f32 {
    let n = states.len() - 1;
    n as f32 + field.at(states[n]) as f32 - field.at(states[0]) as f32
}

/// Redundant steps as the authors' code logs them (HEAD rollout_thread.py:71):
/// `step + d(s_{n-1}) - d(s_0)`, with step = n on success and L + 1 on truncation.
/// About one more than [`redundant_steps`]; kept so figures compare with the paper's.
pub fn redundant_steps_code(field: &DistanceField, states: &[usize], terminated: bool) -> f32 {
    let n = states.len() - 1;
    let step = if terminated { n } else { n + 1 };
    step as f32 + field.at(states[n - 1]) as f32 - field.at(states[0]) as f32
}
