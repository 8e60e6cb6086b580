//! Learning the sharing agent Z, eqs. (6)-(10) (spec §7), and its use with the bound Z_c.

use serde::{Deserialize, Serialize};

use super::Variant;
use crate::env::N_ACTIONS;
use crate::rollout::ActionStats;

/// The unordered task pairs i < j, in the order of the Z networks.
pub fn pairs(n_tasks: usize) -> Vec<(usize, usize)> {
    (0..n_tasks)
        .flat_map(|i| (i + 1..n_tasks).map(move |j| (i, j)))
        .collect()
}

/// How E[A | s, a] of eqs. (6)-(7) is estimated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ZAdvantage {
    /// The sum of the batch's advantages at (s, a), as the authors' code ("fix learning Z").
    Sum,
    /// Their mean, the paper's literal eqs. (6)-(7).
    Mean,
}

/// Z's share probabilities with the confidence bound Z_c applied (spec §6 step 1):
/// `P_share(s, i, j) = max(Z_ij(share|s) − Z_c, 0)`, and `P_share(s, i, i) = 1`.
#[derive(Clone, Debug)]
pub struct ZShare {
    n_tasks: usize,
    /// `p[pair][cell]`.
    p: Vec<Vec<f32>>,
    pair_of: Vec<usize>,
}

impl ZShare {
    /// From the raw `Z_ij(share|s)` of every pair (in [`pairs`] order) on every cell.
    pub fn new(n_tasks: usize, raw_share: &[Vec<f32>], z_c: f32) -> Self {
        let mut pair_of = vec![usize::MAX; n_tasks * n_tasks];
        for (p, (i, j)) in pairs(n_tasks).into_iter().enumerate() {
            pair_of[i * n_tasks + j] = p;
            pair_of[j * n_tasks + i] = p;
        }
        let p = raw_share
            .iter()
            // NaN (Z not evaluated at the cell) stays NaN, for `p_share` to catch.
            .map(|row| {
                row.iter()
                    .map(|&z| if z.is_nan() { z } else { (z - z_c).max(0.0) })
                    .collect()
            })
            .collect();
        ZShare { n_tasks, p, pair_of }
    }

    pub fn p_share(&self, cell: usize, i: usize, j: usize) -> f32 {
        if i == j {
            1.0
        } else {
            let p = self.p[self.pair_of[i * self.n_tasks + j]][cell];
            assert!(!p.is_nan(), "Z_{i}{j} was not evaluated at cell {cell}");
            p
        }
    }
}

/// The cells at which an iteration reads each pair's Z_ij (in [`pairs`] order), ascending,
/// from `acted[k][c]`: whether task k took an action at cell c in this batch. Its samples
/// (eqs. 6-10) lie where task i or j took an action, and so do the share decisions for them
/// and, under c09, the mixture weights W_i (eq. 4 sums over the tasks that took the action
/// at s); under HEAD the mixture at a state any task visited weighs every pair. With
/// `every_cell` (iterations that record Z maps), all free cells.
pub fn z_cells(acted: &[Vec<bool>], variant: Variant, every_cell: bool) -> Vec<Vec<usize>> {
    let n_cells = acted.first().map_or(0, Vec::len);
    let any_task = |c: usize| acted.iter().any(|task| task[c]);
    pairs(acted.len())
        .into_iter()
        .map(|(i, j)| {
            (0..n_cells)
                .filter(|&c| {
                    every_cell
                        || match variant {
                            Variant::C09 => acted[i][c] || acted[j][c],
                            Variant::Head => any_task(c),
                        }
                })
                .collect()
        })
        .collect()
}

/// Class indices of Z's output (spec §5): 0 = non-share, 1 = share.
pub const NON_SHARE: usize = 0;
pub const SHARE: usize = 1;

/// One training sample of a pair network: the term `w · (−log Z(label|s))` of eq. (10).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ZSample {
    pub cell: usize,
    pub label: usize,
    pub weight: f32,
}

/// Z samples of every pair (in [`pairs`] order) from the batch statistics (spec §7):
/// on a state visited by one task of the pair only, 8 non-share samples of weight p_z;
/// on a state both visited, per action, label = [a_i·a_j > 0] (eq. 9) and weight
/// `min(|a_i|, |a_j|)` (eq. 8) where the product is non-zero; nothing otherwise.
pub fn z_samples(
    stats: &ActionStats,
    n_cells: usize,
    n_tasks: usize,
    estimate: ZAdvantage,
    p_z: f32,
) -> Vec<Vec<ZSample>> {
    let expected = |cell, task, a| {
        let sum = stats.sum(cell, task, a);
        match estimate {
            ZAdvantage::Sum => sum,
            ZAdvantage::Mean => match stats.count(cell, task, a) {
                0 => 0.0,
                c => sum / c as f32,
            },
        }
    };
    pairs(n_tasks)
        .into_iter()
        .map(|(i, j)| {
            let mut out = Vec::new();
            for cell in 0..n_cells {
                match (stats.visited(cell, i), stats.visited(cell, j)) {
                    (false, false) => {}
                    (true, true) => {
                        for a in 0..N_ACTIONS {
                            let (ai, aj) = (expected(cell, i, a), expected(cell, j, a));
                            let prod = ai * aj;
                            if prod != 0.0 {
                                let label = if prod > 0.0 { SHARE } else { NON_SHARE };
                                out.push(ZSample {
                                    cell,
                                    label,
                                    weight: ai.abs().min(aj.abs()),
                                });
                            }
                        }
                    }
                    // A state specialised to one task: the small penalty p_z, once per action.
                    _ => out.extend((0..N_ACTIONS).map(|_| ZSample {
                        cell,
                        label: NON_SHARE,
                        weight: p_z,
                    })),
                }
            }
            out
        })
        .collect()
}
