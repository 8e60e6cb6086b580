//! Dynamics of the grid world (spec §2): 8 king moves, blocked moves stay, corner cutting
//! allowed, -0.01 per step, +1 on the task's own goal (the episode ends), at most 50 actions.

use super::map::{Map, Pos};

/// The 8 actions as (dx, dy), y pointing down the rows, in the authors' order:
/// up, up-left, left, down-left, down, down-right, right, up-right.
pub const ACTIONS: [(i32, i32); 8] = [(0, -1), (-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1)];
pub const N_ACTIONS: usize = ACTIONS.len();

/// Episode length limit L (HEAD: at most 50 actions).
pub const MAX_ACTIONS: usize = 50;
/// Reward of every step that does not reach the own goal (wall bumps included).
pub const STEP_REWARD: f32 = -0.01;
/// Reward of the step that reaches the own goal (+1.0, not +0.99).
pub const GOAL_REWARD: f32 = 1.0;

/// The cell reached from free cell `cell` by `action`: the target if it is free, else `cell`.
/// Only the target is checked, so diagonal moves between two walls are allowed.
pub fn next_cell(map: &Map, cell: usize, action: usize) -> usize {
    let p = map.cells[cell];
    let (dx, dy) = ACTIONS[action];
    let target = Pos::new((p.x as i32 + dx) as usize, (p.y as i32 + dy) as usize);
    map.cell_at(target).unwrap_or(cell)
}

/// One transition of task `task`: (next cell, reward, terminated).
pub fn step(map: &Map, task: usize, cell: usize, action: usize) -> (usize, f32, bool) {
    let next = next_cell(map, cell, action);
    if next == map.goals[task] {
        (next, GOAL_REWARD, true)
    } else {
        (next, STEP_REWARD, false)
    }
}
