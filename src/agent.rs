//! The networks of a run with their optimizers, the iteration's snapshot of them, and their
//! one full-batch update per iteration.

use std::sync::Arc;

use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use rand::Rng;

use crate::cpu::par_map;
use crate::env::{Map, N_ACTIONS};
use crate::error::{Error, Result};
use crate::losses::{Layout, Loss, Targets, squared_error, weighted_nll};
use crate::nets::ops::loss::softmax_rows;
use crate::nets::{Mlp, MlpConfig, OneHotRows};
use crate::optim::OptimizerKind;
use crate::sharing::z::{SHARE, pairs};

/// A network, its optimizer and learning rate.
#[derive(Clone)]
pub struct Trained {
    pub net: Mlp,
    pub optim: ModuleOptimizer,
    pub lr: f64,
    /// Name used in errors and checkpoints: `policy_0`, `value_1`, `z_0_1`, ...
    pub name: String,
}

impl Trained {
    /// The loss on targets `t` at the snapshot's parameters (None for an empty batch), a
    /// scalar in Burn's autodiff graph: on the snapshot's kept outputs for per-row targets,
    /// on a fresh reference forward pass over the samples' rows for per-sample targets.
    /// Fails on a non-finite loss, naming the network.
    fn loss(
        &self,
        t: &Targets,
        rows: &Arc<OneHotRows>,
        kept: Option<Evaluated>,
        loss: Loss,
    ) -> Result<Option<(f32, Tensor<1>)>> {
        if t.is_empty() {
            return Ok(None);
        }
        let loss = match (t.layout(), kept) {
            (Layout::PerRow, Some(kept)) => loss(kept.outputs, &t.on_rows(&kept.rows)),
            (Layout::PerRow, None) => loss(self.net.forward(rows), t),
            (Layout::PerSample, _) => loss(self.net.forward_reference(&rows.select(t.rows())), t),
        };
        let value = loss.clone().into_scalar::<f32>();
        if !value.is_finite() {
            return Err(Error::Numerical(format!(
                "the loss of network {} is {value}",
                self.name
            )));
        }
        Ok(Some((value, loss)))
    }

    /// The loss's gradient with respect to every parameter, by Burn's autodiff.
    fn gradients(&self, loss: Tensor<1>) -> GradientsParams {
        GradientsParams::from_grads(loss.backward(), &self.net)
    }

    /// One optimizer step.
    fn step(&mut self, grads: GradientsParams) {
        // Moved, not cloned: a clone would share every parameter buffer with `self.net`
        // and make the optimizer copy it instead of updating it in place.
        self.net = self.optim.step(self.lr, self.net.take(), grads);
    }
}

/// Network sizes, learning rates and optimizer of an agent.
#[derive(Clone, Debug)]
pub struct AgentConfig {
    pub hidden: Vec<usize>,
    pub lr_policy: f64,
    pub lr_value: f64,
    pub lr_z: f64,
    pub optimizer: OptimizerKind,
}

/// The networks of one method: per-task π_k and V_k (or Baseline-2's one compound π and V),
/// and, for Z-sharing, one Z network per unordered pair.
#[derive(Clone)]
pub struct Agent {
    pub policies: Vec<Trained>,
    pub values: Vec<Trained>,
    pub z: Vec<Trained>,
    /// Input rows of π and V: free cells, or (task, cell) task-major for the compound nets.
    task_rows: Arc<OneHotRows>,
    /// Input rows of Z: free cells.
    cell_rows: Arc<OneHotRows>,
    n_tasks: usize,
    index: RowIndex,
}

/// Where a task's state sits among π's and V's input rows, and which network is the task's:
/// per-task networks on the free cells, or Baseline-2's compound ones on (task, cell) rows,
/// task-major.
#[derive(Clone, Copy, Debug)]
pub struct RowIndex {
    n_cells: usize,
    compound: bool,
}

impl RowIndex {
    /// Input row of (task, cell) for π and V.
    pub fn row(self, task: usize, cell: usize) -> usize {
        if self.compound {
            task * self.n_cells + cell
        } else {
            cell
        }
    }

    /// Index of task k's policy and value network.
    pub fn net_of(self, task: usize) -> usize {
        if self.compound { 0 } else { task }
    }

    /// The (task, cell) of input row `row` of π/V network `net`.
    fn task_cell(self, net: usize, row: usize) -> (usize, usize) {
        if self.compound {
            (row / self.n_cells, row % self.n_cells)
        } else {
            (net, row)
        }
    }
}

/// The three kinds of networks, in checkpoint order ([`Agent::all`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Policy,
    Value,
    Z,
}

/// The networks at the iteration's parameters (spec §6 step 1): π_k(·|s) on every free cell
/// for the rollouts ([`Agent::snapshot`]); then V_k(s) on the cells task k's episodes
/// visited and raw Z_ij(share|s) on the cells its sharing decisions and samples need
/// ([`Agent::evaluate`]): evaluating V and Z only where the iteration reads them is the same
/// math with fewer rows. Tables hold NaN at cells not evaluated. For per-row targets the
/// outputs are kept, graph and all, so each network's loss is computed on these forward
/// passes ([`Snapshot::take_kept`]).
pub struct Snapshot {
    pub pi: Vec<Vec<[f32; N_ACTIONS]>>,
    pub v: Vec<Vec<f32>>,
    pub z_share: Vec<Vec<f32>>,
    layout: Layout,
    /// Per [`Kind`]: each network's kept outputs (none for per-sample targets, whose losses
    /// run their own forward pass per sample).
    kept: [Vec<Evaluated>; 3],
}

impl Snapshot {
    /// Moves out the kept outputs of the networks of `kind`, for their losses.
    pub fn take_kept(&mut self, kind: Kind) -> Kept {
        Kept {
            kind,
            outputs: std::mem::take(&mut self.kept[kind as usize]),
        }
    }
}

/// One network's outputs on some of its rows (ascending row indices), in the autodiff graph.
struct Evaluated {
    rows: Vec<usize>,
    outputs: Tensor<2>,
}

/// The kept outputs of one kind of network ([`Snapshot::take_kept`]).
pub struct Kept {
    kind: Kind,
    outputs: Vec<Evaluated>,
}

/// One network's part of an update: its loss at the snapshot's parameters, and then its
/// gradient.
pub enum Pending {
    /// The loss's value and the loss in the autodiff graph, its backward pass still to run.
    Loss(f32, Box<Tensor<1>>),
    /// The loss's value and its gradient with respect to every parameter.
    Gradient(f32, GradientsParams),
}

impl Pending {
    pub fn value(&self) -> f32 {
        match self {
            Pending::Loss(v, _) | Pending::Gradient(v, _) => *v,
        }
    }
}

/// The loss targets of every network for one iteration.
pub struct AgentTargets {
    pub policy: Vec<Targets>,
    pub value: Vec<Targets>,
    pub z: Vec<Targets>,
}

/// Loss values of one update (NaN where a network's batch was empty and it was skipped).
#[derive(Clone, Debug, Default)]
pub struct UpdateLosses {
    pub policy: Vec<f32>,
    pub value: Vec<f32>,
    pub z: Vec<f32>,
}

/// One network's evaluation: its input rows (ascending) among all of its kind's, and whether
/// its outputs are softmax'd.
struct Evaluation<'a> {
    trained: &'a Trained,
    all_rows: &'a Arc<OneHotRows>,
    rows: Vec<usize>,
    probs: bool,
}

/// Evaluates every network on its rows: through the MLP op for per-row targets, by the
/// reference's dense product for per-sample ones. Returns the outputs there (softmax'd where
/// asked) and what the update keeps of them (nothing for per-sample targets). Fails on
/// non-finite outputs, naming the network.
fn evaluate_nets(jobs: Vec<Evaluation>, layout: Layout) -> Result<Vec<(Vec<f32>, Option<Evaluated>)>> {
    // The networks are independent: evaluated side by side on the run's threads, each by
    // the same arithmetic as alone.
    par_map(jobs, |job| {
        let Evaluation {
            trained,
            all_rows,
            rows,
            probs,
        } = job;
        let input = if rows.len() == all_rows.len() {
            all_rows.clone()
        } else {
            Arc::new(all_rows.select(&rows))
        };
        let outputs = match layout {
            Layout::PerRow => trained.net.forward(&input),
            Layout::PerSample => trained.net.forward_reference(&input),
        };
        let raw: Vec<f32> = outputs.clone().into_data().try_to_vec().expect("f32 network outputs");
        let values = if probs {
            softmax_rows(&raw, outputs.dims()[1])
        } else {
            raw
        };
        if values.iter().any(|x| !x.is_finite()) {
            return Err(Error::Numerical(format!(
                "network {} outputs NaN or infinity at the iteration's snapshot",
                trained.name
            )));
        }
        let kept = (layout == Layout::PerRow).then_some(Evaluated { rows, outputs });
        Ok((values, kept))
    })
    .into_iter()
    .collect()
}

/// The networks of one [`Kind`], their input rows and their loss ([`Agent::groups`]).
pub struct Group<'a> {
    kind: Kind,
    nets: &'a mut [Trained],
    rows: &'a Arc<OneHotRows>,
    loss: Loss,
}

impl Group<'_> {
    /// Each network's loss on its `targets` at the snapshot's parameters (None where the
    /// batch is empty; spec §6 step 5), on the outputs `kept` of the same snapshot, side by
    /// side on the run's threads. Fails on the first non-finite loss in network order,
    /// naming the network.
    pub fn losses(&self, kept: Kept, targets: &[Targets]) -> Result<Vec<Option<Pending>>> {
        assert_eq!(kept.kind, self.kind, "outputs kept of another kind of network");
        // A network without kept outputs (per-sample targets) runs its own forward pass.
        let kept = kept
            .outputs
            .into_iter()
            .map(Some)
            .chain(std::iter::repeat_with(|| None));
        let jobs: Vec<_> = self.nets.iter().zip(targets).zip(kept).collect();
        par_map(jobs, |((trained, t), kept)| {
            let loss = trained.loss(t, self.rows, kept, self.loss)?;
            Ok(loss.map(|(value, loss)| Pending::Loss(value, Box::new(loss))))
        })
        .into_iter()
        .collect()
    }

    /// Each loss's gradient by Burn's autodiff (`backward()`), without stepping.
    pub fn backward(&self, losses: Vec<Option<Pending>>) -> Vec<Option<Pending>> {
        let jobs: Vec<_> = self.nets.iter().zip(losses).collect();
        par_map(jobs, |(trained, pending)| {
            pending.map(|pending| {
                let value = pending.value();
                Pending::Gradient(value, pending.into_gradients(trained))
            })
        })
    }
}

impl Pending {
    fn into_gradients(self, trained: &Trained) -> GradientsParams {
        match self {
            Pending::Loss(_, loss) => trained.gradients(*loss),
            Pending::Gradient(_, grads) => grads,
        }
    }
}

/// One RMSProp step per network of each group with a non-empty batch (spec §6 step 5;
/// §9.4b: an empty batch skips its network), from its pending loss (checked finite before,
/// so a fault fails the update before any network has stepped): `loss.backward()` where it
/// has not run yet, the network's `GradientsParams`, the optimizer's step. Returns each
/// network's loss (NaN where skipped), per group.
pub fn step<const G: usize>(groups: [(&mut Group, Vec<Option<Pending>>); G]) -> [Vec<f32>; G] {
    let counts = groups.each_ref().map(|(g, _)| g.nets.len());
    let nets: Vec<(&mut Trained, Option<Pending>)> = groups
        .into_iter()
        .flat_map(|(group, pending)| group.nets.iter_mut().zip(pending))
        .collect();
    // Side by side on the run's threads, a network at a time from one queue: the networks
    // share nothing, so each comes out as it would alone.
    let mut values: Vec<f32> = par_map(nets, |(trained, pending)| match pending {
        None => f32::NAN,
        Some(pending) => {
            let value = pending.value();
            let grads = pending.into_gradients(trained);
            trained.step(grads);
            value
        }
    });
    counts.map(|n| {
        let rest = values.split_off(n);
        std::mem::replace(&mut values, rest)
    })
}

/// About how many bytes an agent's networks need while training on `map`: per network its
/// parameters four times over (θ, the gradient, RMSProp's mean square, the copy a step makes)
/// and its activations on every input row twice (the forward's, the backward's δ).
pub fn memory_estimate(map: &Map, compound: bool, with_z: bool, hidden: &[usize]) -> f64 {
    let (n, cells, size_m) = (map.n_tasks(), map.cells.len(), map.size_m());
    let net = |d_in: usize, d_out: usize, rows: usize| {
        let mut sizes = vec![d_in];
        sizes.extend(hidden);
        sizes.push(d_out);
        let params: f64 = sizes.windows(2).map(|w| (w[0] as f64 + 1.0) * w[1] as f64).sum();
        let acts: f64 = sizes[1..].iter().map(|&w| (rows * w) as f64).sum();
        4.0 * (4.0 * params + 2.0 * acts)
    };
    let task_nets = if compound {
        net(size_m + n, N_ACTIONS, n * cells) + net(size_m + n, 1, n * cells)
    } else {
        n as f64 * (net(size_m, N_ACTIONS, cells) + net(size_m, 1, cells))
    };
    let z_nets = if with_z {
        pairs(n).len() as f64 * net(size_m, 2, cells)
    } else {
        0.0
    };
    task_nets + z_nets
}

impl Agent {
    /// Initialises every network from `rng` (the same seed gives the same weights).
    pub fn new(
        map: &Map,
        compound: bool,
        with_z: bool,
        config: &AgentConfig,
        device: &Device,
        rng: &mut impl Rng,
    ) -> Self {
        let n = map.n_tasks();
        let size_m = map.size_m();
        let onehots: Vec<usize> = (0..map.cells.len()).map(|c| map.onehot(c)).collect();
        let cell_rows = OneHotRows {
            active: onehots.clone(),
            per_row: 1,
        };
        let (task_rows, d_input, n_nets) = if compound {
            let active = (0..n)
                .flat_map(|k| onehots.iter().flat_map(move |&h| [h, size_m + k]))
                .collect();
            (OneHotRows { active, per_row: 2 }, size_m + n, 1)
        } else {
            (cell_rows.clone(), size_m, n)
        };
        let mut make = |d_in: usize, d_out: usize, lr: f64, name: String| {
            let cfg = MlpConfig {
                d_input: d_in,
                hidden: config.hidden.clone(),
                d_output: d_out,
            };
            Trained {
                net: cfg.init(device, rng),
                optim: config.optimizer.build(),
                lr,
                name,
            }
        };
        let mut policies = Vec::new();
        let mut values = Vec::new();
        for k in 0..n_nets {
            let tag = if compound {
                "compound".to_string()
            } else {
                k.to_string()
            };
            policies.push(make(d_input, N_ACTIONS, config.lr_policy, format!("policy_{tag}")));
            values.push(make(d_input, 1, config.lr_value, format!("value_{tag}")));
        }
        let z = if with_z {
            pairs(n)
                .into_iter()
                .map(|(i, j)| make(size_m, 2, config.lr_z, format!("z_{i}_{j}")))
                .collect()
        } else {
            Vec::new()
        };
        Agent {
            policies,
            values,
            z,
            task_rows: Arc::new(task_rows),
            cell_rows: Arc::new(cell_rows),
            n_tasks: n,
            index: RowIndex {
                n_cells: map.cells.len(),
                compound,
            },
        }
    }

    /// Where each task's states sit among π's and V's input rows.
    pub fn index(&self) -> RowIndex {
        self.index
    }

    /// Input row of (task, cell) for π and V.
    pub fn row(&self, task: usize, cell: usize) -> usize {
        self.index.row(task, cell)
    }

    /// Index of task k's policy and value network.
    pub fn net_of(&self, task: usize) -> usize {
        self.index.net_of(task)
    }

    pub fn n_task_rows(&self) -> usize {
        self.task_rows.len()
    }

    /// π_k on every free cell (spec §6 step 1: the rollouts may go anywhere). V and Z come
    /// after the rollouts, where they are read ([`Agent::evaluate`]).
    /// For per-sample targets (`layout`, the reference) the networks are evaluated by the
    /// dense product and nothing is kept.
    pub fn snapshot(&self, layout: Layout) -> Result<Snapshot> {
        let jobs = self
            .policies
            .iter()
            .map(|trained| Evaluation {
                trained,
                all_rows: &self.task_rows,
                rows: (0..self.task_rows.len()).collect(),
                probs: true,
            })
            .collect();
        let (probs, policy): (Vec<_>, Vec<_>) = evaluate_nets(jobs, layout)?.into_iter().unzip();
        let (f, n) = (self.index.n_cells, self.n_tasks);
        let mut pi = vec![vec![[0.0; N_ACTIONS]; f]; n];
        for (k, pi_k) in pi.iter_mut().enumerate() {
            for (c, p) in pi_k.iter_mut().enumerate() {
                let row = self.row(k, c);
                p.copy_from_slice(&probs[self.net_of(k)][row * N_ACTIONS..(row + 1) * N_ACTIONS]);
            }
        }
        Ok(Snapshot {
            pi,
            v: vec![vec![f32::NAN; f]; n],
            z_share: vec![vec![f32::NAN; f]; self.z.len()],
            layout,
            kept: [policy.into_iter().flatten().collect(), Vec::new(), Vec::new()],
        })
    }

    /// V_k at the snapshot's parameters on the cells `value_cells[k]` of each task k (its
    /// episodes' states: the returns and advantages of spec §6 step 3 read V there only),
    /// and raw Z_ij(share|s) on the cells `share_cells[p]` of each pair p (in [`pairs`] order;
    /// [`crate::sharing::z::z_cells`] says where an iteration reads them; none without Z).
    /// Both read the same snapshot, so all of these networks are evaluated side by side.
    pub fn evaluate(
        &self,
        snapshot: &mut Snapshot,
        value_cells: &[Vec<usize>],
        share_cells: &[Vec<usize>],
    ) -> Result<()> {
        let mut value_rows = vec![Vec::new(); self.values.len()];
        for (k, cells) in value_cells.iter().enumerate() {
            value_rows[self.net_of(k)].extend(cells.iter().map(|&c| self.row(k, c)));
        }
        for rows in &mut value_rows {
            rows.sort_unstable();
            rows.dedup();
        }
        let values = self.values.iter().zip(&value_rows).map(|(trained, rows)| Evaluation {
            trained,
            all_rows: &self.task_rows,
            rows: rows.clone(),
            probs: false,
        });
        let shares = self.z.iter().zip(share_cells).map(|(trained, cells)| Evaluation {
            trained,
            all_rows: &self.cell_rows,
            rows: cells.clone(),
            probs: true,
        });
        let mut out = evaluate_nets(values.chain(shares).collect(), snapshot.layout)?;
        let shares = out.split_off(self.values.len());
        for (net, ((v, kept), rows)) in out.into_iter().zip(&value_rows).enumerate() {
            for (&row, v) in rows.iter().zip(v) {
                let (task, cell) = self.index.task_cell(net, row);
                snapshot.v[task][cell] = v;
            }
            snapshot.kept[Kind::Value as usize].extend(kept);
        }
        for ((table, (probs, kept)), cells) in snapshot.z_share.iter_mut().zip(shares).zip(share_cells) {
            for (&cell, p) in cells.iter().zip(probs.chunks_exact(2)) {
                table[cell] = p[SHARE];
            }
            snapshot.kept[Kind::Z as usize].extend(kept);
        }
        Ok(())
    }

    /// Fresh, empty targets for every network.
    pub fn targets(&self, layout: Layout) -> AgentTargets {
        let rows = self.task_rows.len();
        AgentTargets {
            policy: self
                .policies
                .iter()
                .map(|_| Targets::new(layout, rows, N_ACTIONS))
                .collect(),
            value: self.values.iter().map(|_| Targets::new(layout, rows, 3)).collect(),
            z: self
                .z
                .iter()
                .map(|_| Targets::new(layout, self.index.n_cells, 2))
                .collect(),
        }
    }

    /// The networks of each kind (in [`Kind`] order) with their input rows and loss,
    /// borrowed apart, so that the kinds can be updated side by side.
    pub fn groups(&mut self) -> [Group<'_>; 3] {
        [
            (Kind::Policy, &mut self.policies, &self.task_rows, weighted_nll as Loss),
            (Kind::Value, &mut self.values, &self.task_rows, squared_error),
            (Kind::Z, &mut self.z, &self.cell_rows, weighted_nll),
        ]
        .map(|(kind, nets, rows, loss)| Group { kind, nets, rows, loss })
    }

    /// Every network, in checkpoint order.
    pub fn all(&self) -> impl Iterator<Item = &Trained> {
        self.policies.iter().chain(&self.values).chain(&self.z)
    }

    pub fn all_mut(&mut self) -> impl Iterator<Item = &mut Trained> {
        self.policies
            .iter_mut()
            .chain(self.values.iter_mut())
            .chain(self.z.iter_mut())
    }
}
