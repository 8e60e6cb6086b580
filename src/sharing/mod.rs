//! The sharing objective, eqs. (3)-(4): share decisions, the mixture W_i, and the PPO-style
//! clip, turned into per-sample policy-gradient weights T (spec §6 step 5, §9.1).
//!
//! Eq. (3) at θ_old, with one gradient step per iteration, has the gradient
//! `Σ T ∇log π_i(a|s)` with `T = r·Ψ_k` on the samples whose clipped term is not the minimum
//! (`r = π_i(a|s) / W_i(a|s)`), and zero elsewhere; so a sample is either kept with weight T
//! or dropped.

pub mod z;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::env::{N_ACTIONS, Oracle};
use crate::rollout::{ActionStats, Sample};
use z::ZShare;

/// The two coherent variants of the authors' code (spec §9.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// c09 (and the official port): W_i over tasks that took the action at s; clipped own
    /// samples are dropped from the policy batch. The value net still gets every own sample.
    C09,
    /// HEAD: W_i over all sharing tasks; clipped own samples fall back to T = A.
    Head,
}

/// Where share decisions come from: `weight` enters the mixture W_i (eq. 4), `decide` draws
/// the sharing action z (for i = k both are 1).
pub trait ShareDecisions {
    /// Weight of task k in W_i at `cell`: the oracle's 0/1, or Z's P_share(s, k, i).
    fn weight(&self, cell: usize, k: usize, i: usize) -> f32;
    /// The sharing action z for one sample of task k offered to task i.
    fn decide(&self, cell: usize, k: usize, i: usize, rng: &mut impl Rng) -> bool;
}

impl ShareDecisions for Oracle {
    fn weight(&self, cell: usize, k: usize, i: usize) -> f32 {
        self.share(cell, k, i) as u8 as f32
    }

    fn decide(&self, cell: usize, k: usize, i: usize, _rng: &mut impl Rng) -> bool {
        self.share(cell, k, i)
    }
}

impl ShareDecisions for ZShare {
    fn weight(&self, cell: usize, k: usize, i: usize) -> f32 {
        self.p_share(cell, k, i)
    }

    /// z ~ Bernoulli(P_share(s, k, i)), drawn independently per sample and target.
    fn decide(&self, cell: usize, k: usize, i: usize, rng: &mut impl Rng) -> bool {
        k == i || rng.random::<f32>() < self.p_share(cell, k, i)
    }
}

/// One entry of a policy batch: the loss term `T · (−log π(a|s))`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolicyEntry {
    pub cell: usize,
    pub action: usize,
    pub weight: f32,
}

/// The policy batch of every target task, and what sharing did.
#[derive(Clone, Debug, Default)]
pub struct SharedBatches {
    /// `entries[i]`: π_i's batch, shared samples of the other tasks first, then its own.
    pub entries: Vec<Vec<PolicyEntry>>,
    /// Samples of other tasks accepted into π_i's batch.
    pub shared_in: Vec<usize>,
    /// Own samples whose clipped term was the minimum (dropped under c09, T = A under HEAD).
    pub own_clipped: Vec<usize>,
}

/// Eq. (4): `W_i(a|s) = Σ_k w_ik π_k^old(a|s) / Σ_k w_ik`, over the tasks k sharing s with i
/// (c09: only those with k = i or C[s][k][a] > 0).
pub fn mixture(
    pi: &[Vec<[f32; N_ACTIONS]>],
    sharing: &impl ShareDecisions,
    stats: &ActionStats,
    variant: Variant,
    cell: usize,
    action: usize,
    i: usize,
) -> f32 {
    let (mut num, mut den) = (0.0f32, 0.0f32);
    for (k, pi_k) in pi.iter().enumerate() {
        if variant == Variant::C09 && k != i && stats.count(cell, k, action) == 0 {
            continue;
        }
        let w = if k == i { 1.0 } else { sharing.weight(cell, k, i) };
        num += w * pi_k[cell][action];
        den += w;
    }
    num / den
}

/// The clip of eq. (3) at θ_old: the sample keeps its gradient unless the clipped term
/// `clip(r, 1−ε, 1+ε)·A` is the strict minimum of the two.
pub fn keeps_gradient(r: f32, adv: f32, clip: f32) -> bool {
    let clipped = r.clamp(1.0 - clip, 1.0 + clip);
    (1.0 - clip..=1.0 + clip).contains(&r) || clipped * adv > r * adv
}

/// Builds every task's policy batch from all tasks' samples (eq. 3 with W_i of eq. 4, Ψ_k = A).
pub fn build_batches(
    samples: &[Vec<Sample>],
    pi: &[Vec<[f32; N_ACTIONS]>],
    sharing: &impl ShareDecisions,
    stats: &ActionStats,
    variant: Variant,
    clip: f32,
    rng: &mut impl Rng,
) -> SharedBatches {
    let n = samples.len();
    let mut shared: Vec<Vec<PolicyEntry>> = vec![Vec::new(); n];
    let mut own: Vec<Vec<PolicyEntry>> = vec![Vec::new(); n];
    let mut out = SharedBatches {
        shared_in: vec![0; n],
        own_clipped: vec![0; n],
        ..Default::default()
    };
    for (k, task_samples) in samples.iter().enumerate() {
        for s in task_samples {
            for i in 0..n {
                if i != k && !sharing.decide(s.cell, k, i, rng) {
                    continue;
                }
                let r = pi[i][s.cell][s.action] / mixture(pi, sharing, stats, variant, s.cell, s.action, i);
                let keep = keeps_gradient(r, s.adv, clip);
                let entry = |weight| PolicyEntry {
                    cell: s.cell,
                    action: s.action,
                    weight,
                };
                if i == k {
                    if keep {
                        own[k].push(entry(r * s.adv));
                    } else {
                        out.own_clipped[k] += 1;
                        if variant == Variant::Head {
                            own[k].push(entry(s.adv));
                        }
                    }
                } else if keep {
                    shared[i].push(entry(r * s.adv));
                    out.shared_in[i] += 1;
                }
            }
        }
    }
    out.entries = shared
        .into_iter()
        .zip(own)
        .map(|(mut s, o)| {
            s.extend(o);
            s
        })
        .collect();
    out
}
