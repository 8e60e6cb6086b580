//! The networks of a run with their optimizers, the iteration's snapshot of them, and their
//! one full-batch update per iteration.

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::activation::softmax;
use burn::tensor::{DType, Device, Tensor, TensorData};
use rand::Rng;

use crate::backend::is_host;
use crate::env::{Map, N_ACTIONS};
use crate::error::{Error, Result};
use crate::hostmlp::{self, Activations};
use crate::losses::{Layout, Loss, SQUARED_ERROR, Targets, WEIGHTED_NLL, softmax_rows};
use crate::nets::{FirstLayer, Mlp, MlpConfig, OneHotRows};
use crate::optim::OptimizerKind;
use crate::zlearn::{SHARE, pairs};

/// A network, its optimizer and learning rate.
#[derive(Clone)]
pub struct Trained {
    pub net: Mlp,
    pub optim: ModuleOptimizer,
    pub lr: f64,
    /// Name used in errors and checkpoints: `policy_0`, `value_1`, `z_0_1`, ...
    pub name: String,
}

/// One network's loss at the snapshot's parameters, ready for its backward pass.
enum NetLoss {
    /// The host pass: the loss gradient with respect to the outputs, and the input rows and
    /// activations the MLP's backward pass needs.
    Host(Vec<f32>, OneHotRows, Activations),
    /// A Burn loss in the autodiff graph.
    Tensor(Tensor<1>),
}

impl Trained {
    /// The loss on targets `t` at the snapshot's parameters (None for an empty batch): on
    /// the host pass written out with its output gradient; otherwise a Burn loss on the kept
    /// graph outputs (per-row targets) or on a fresh forward pass over the samples' rows
    /// (per-sample targets, the reference). Fails on a non-finite loss, naming the network.
    fn loss(
        &self,
        t: &Targets,
        rows: &OneHotRows,
        kept: Option<Evaluated>,
        loss: Loss,
    ) -> Result<Option<(f32, NetLoss)>> {
        if t.is_empty() {
            return Ok(None);
        }
        let (value, net_loss) = match (t.layout(), kept) {
            (Layout::PerRow, Some(kept)) => {
                let t = t.on_rows(&kept.rows);
                match kept.outputs {
                    Outputs::Host(rows, acts) => {
                        let (value, d_out) = (loss.host)(acts.output(), &t);
                        (value, NetLoss::Host(d_out, rows, acts))
                    }
                    Outputs::Tensor(out) => {
                        let loss = (loss.tensor)(out, &t);
                        (loss.clone().into_scalar(), NetLoss::Tensor(loss))
                    }
                }
            }
            (layout, _) => {
                let outputs = match layout {
                    Layout::PerRow => self.net.forward(rows, FirstLayer::Lookup),
                    Layout::PerSample => self.net.forward(&rows.select(t.rows()), FirstLayer::Dense),
                };
                let loss = (loss.tensor)(outputs, t);
                (loss.clone().into_scalar(), NetLoss::Tensor(loss))
            }
        };
        if !value.is_finite() {
            return Err(Error::Numerical(format!(
                "the loss of network {} is {value}",
                self.name
            )));
        }
        Ok(Some((value, net_loss)))
    }

    /// The loss's gradient with respect to every parameter: the MLP's backward pass written
    /// out on host memory, or Burn's through the graph.
    fn gradients(&mut self, loss: NetLoss) -> GradientsParams {
        match loss {
            NetLoss::Host(d_out, rows, acts) => self.host_gradients(&rows, &acts, &d_out),
            NetLoss::Tensor(loss) => GradientsParams::from_grads(loss.backward(), &self.net),
        }
    }

    /// The MLP's backward pass from `d_out` on host memory, as Burn gradients.
    fn host_gradients(&mut self, rows: &OneHotRows, acts: &Activations, d_out: &[f32]) -> GradientsParams {
        let device = self.net.layers[0].weight.device().inner();
        let layer_grads = self
            .net
            .with_host_layers(|layers| hostmlp::backward(layers, rows, acts, d_out));
        let mut params = GradientsParams::new();
        for (layer, g) in self.net.layers.iter().zip(layer_grads) {
            let [fan_in, fan_out] = layer.weight.dims();
            let bias = layer.bias.as_ref().expect("sef layers have a bias");
            params.register(
                layer.weight.id,
                Tensor::<2>::from_data(TensorData::new(g.weight, [fan_in, fan_out]), &device),
            );
            params.register(
                bias.id,
                Tensor::<1>::from_data(TensorData::new(g.bias, [fan_out]), &device),
            );
        }
        params
    }

    /// One optimizer step.
    fn step(&mut self, grads: GradientsParams) {
        // Moved, not cloned: a clone would share every parameter buffer with `self.net`
        // and make the optimizer copy it instead of updating it in place.
        self.net = self.optim.step(self.lr, self.net.take(), grads);
    }
}

/// How a snapshot evaluates the networks, and so where the update's gradients come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pass {
    /// Dense one-hot input, nothing kept: the losses run a fresh forward pass on every
    /// sample (the plain reference; also evaluation).
    Plain,
    /// Every row once, the first layer a lookup, Burn's autodiff graph kept for the per-row
    /// losses (the fast path on GPU backends).
    Graph,
    /// Every row once on host memory with the activations kept; the backward pass written
    /// out ([`hostmlp`]; the fast path on CPU backends).
    Host,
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
    task_rows: OneHotRows,
    /// Input rows of Z: free cells.
    cell_rows: OneHotRows,
    n_tasks: usize,
    n_cells: usize,
    compound: bool,
}

/// The networks at the iteration's parameters (spec §6 step 1): π_k(·|s) on every free cell
/// for the rollouts ([`Agent::snapshot`]); then V_k(s) on the cells task k's episodes
/// visited ([`Agent::evaluate_values`]) and raw Z_ij(share|s) on the cells its sharing
/// decisions and samples need ([`Agent::evaluate_shares`]): evaluating V and Z only where
/// the iteration reads them is the same math with fewer rows. Tables hold NaN at cells not
/// evaluated. On the fast passes the outputs are kept, so the loss reuses these forward
/// passes.
pub struct Snapshot {
    pub pi: Vec<Vec<[f32; N_ACTIONS]>>,
    pub v: Vec<Vec<f32>>,
    pub z_share: Vec<Vec<f32>>,
    pass: Pass,
    kept: Kept,
}

/// One network's outputs on some of its rows (ascending row indices), kept by a fast pass.
struct Evaluated {
    rows: Vec<usize>,
    outputs: Outputs,
}

/// One network's outputs on the rows it was evaluated on, as a pass made them.
enum Outputs {
    /// A Burn tensor: in the autodiff graph on the graph pass, so the loss reuses it.
    Tensor(Tensor<2>),
    /// The host pass's activations, with the input rows its backward pass needs.
    Host(OneHotRows, Activations),
}

impl Outputs {
    /// One network's outputs on `rows` by `pass`.
    fn of(net: &mut Mlp, rows: OneHotRows, pass: Pass) -> Self {
        match pass {
            Pass::Plain => Outputs::Tensor(net.forward(&rows, FirstLayer::Dense)),
            Pass::Graph => Outputs::Tensor(net.forward(&rows, FirstLayer::Lookup)),
            Pass::Host => {
                let acts = net.with_host_layers(|layers| hostmlp::forward(layers, &rows));
                Outputs::Host(rows, acts)
            }
        }
    }

    /// The raw outputs, row-major.
    fn raw(&self) -> Vec<f32> {
        match self {
            Outputs::Tensor(t) => read(t.clone().detach()),
            Outputs::Host(_, acts) => acts.output().to_vec(),
        }
    }

    /// Softmax over each row (π's and Z's class probabilities).
    fn probs(&self) -> Vec<f32> {
        match self {
            Outputs::Tensor(t) => read(softmax(t.clone().detach(), 1)),
            Outputs::Host(_, acts) => softmax_rows(acts.output(), acts.width()),
        }
    }
}

/// Every network's outputs, kept by a fast pass for the update (empty on the plain pass,
/// whose losses run their own forward pass per sample).
#[derive(Default)]
struct Kept {
    policy: Vec<Evaluated>,
    value: Vec<Evaluated>,
    z: Vec<Evaluated>,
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

fn read(t: Tensor<2>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().expect("f32 network outputs")
}

/// Evaluates each network `nets[i]` on the rows `rows_of[i]` (ascending) of `all_rows` by
/// `pass`: its outputs there, softmax'd with `probs`, with the rows and outputs they came
/// from. Fails on non-finite outputs, naming the network.
fn evaluate_nets(
    nets: &mut [Trained],
    all_rows: &OneHotRows,
    rows_of: Vec<Vec<usize>>,
    pass: Pass,
    probs: bool,
) -> Result<(Vec<Vec<f32>>, Vec<Evaluated>)> {
    let mut out = Vec::with_capacity(nets.len());
    let mut kept = Vec::new();
    for (trained, rows) in nets.iter_mut().zip(rows_of) {
        let input = if rows.len() == all_rows.len() {
            all_rows.clone()
        } else {
            all_rows.select(&rows)
        };
        let outputs = Outputs::of(&mut trained.net, input, pass);
        let values = if probs { outputs.probs() } else { outputs.raw() };
        if values.iter().any(|x| !x.is_finite()) {
            return Err(Error::Numerical(format!(
                "network {} outputs NaN or infinity at the iteration's snapshot",
                trained.name
            )));
        }
        out.push(values);
        kept.push(Evaluated { rows, outputs });
    }
    Ok((out, kept))
}

/// What `pass` keeps of its evaluations for the update: the fast passes' outputs; nothing
/// on the plain pass, whose losses run a forward pass per sample.
fn kept_by(pass: Pass, evaluated: Vec<Evaluated>) -> Vec<Evaluated> {
    if pass == Pass::Plain { Vec::new() } else { evaluated }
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
            task_rows,
            cell_rows,
            n_tasks: n,
            n_cells: map.cells.len(),
            compound,
        }
    }

    /// Input row of (task, cell) for π and V.
    pub fn row(&self, task: usize, cell: usize) -> usize {
        if self.compound {
            task * self.n_cells + cell
        } else {
            cell
        }
    }

    /// Index of task k's policy and value network.
    pub fn net_of(&self, task: usize) -> usize {
        if self.compound { 0 } else { task }
    }

    pub fn n_task_rows(&self) -> usize {
        self.task_rows.len()
    }

    /// The fast path's pass for this agent's device: written out on host memory for f32
    /// networks on a CPU backend, Burn's graph elsewhere.
    pub fn fast_pass(&self) -> Pass {
        let weight = &self.policies[0].net.layers[0].weight;
        if is_host(&weight.device()) && weight.dtype() == DType::F32 {
            Pass::Host
        } else {
            Pass::Graph
        }
    }

    /// Whether the parameters are tracked by Burn's autodiff. The plain and graph passes
    /// need it for their backward pass; the host pass writes its own, and untracked
    /// parameters spare it a graph registration for every parameter it and the optimizer
    /// hand back, which Burn frees only inside a `backward()` the host pass never calls
    /// (measured on map 2 z E=24: 0.5 ms/it, and RSS grew 85 -> 173 MB over 300 iterations
    /// until swept). Switching costs one pass over the parameters, only when the pass changes.
    fn track_gradients(&mut self, tracked: bool) {
        for t in self.all_mut() {
            if t.net.layers[0].weight.is_require_grad() != tracked {
                t.net = t.net.take().set_require_grad(tracked);
            }
        }
    }

    /// π_k on every free cell (spec §6 step 1: the rollouts may go anywhere). V and Z come
    /// after the rollouts, where they are read ([`Agent::evaluate_values`],
    /// [`Agent::evaluate_shares`]).
    pub fn snapshot(&mut self, pass: Pass) -> Result<Snapshot> {
        self.track_gradients(pass != Pass::Host);
        let every_row = vec![(0..self.task_rows.len()).collect(); self.policies.len()];
        let (probs, policy) = evaluate_nets(&mut self.policies, &self.task_rows, every_row, pass, true)?;
        let (f, n) = (self.n_cells, self.n_tasks);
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
            pass,
            kept: Kept {
                policy: kept_by(pass, policy),
                ..Kept::default()
            },
        })
    }

    /// V_k at the snapshot's parameters on the cells `cells[k]` of each task k (its
    /// episodes' states: the returns and advantages of spec §6 step 3 read V there only).
    pub fn evaluate_values(&mut self, snapshot: &mut Snapshot, cells: &[Vec<usize>]) -> Result<()> {
        let mut rows_of = vec![Vec::new(); self.values.len()];
        for (k, cells) in cells.iter().enumerate() {
            rows_of[self.net_of(k)].extend(cells.iter().map(|&c| self.row(k, c)));
        }
        for rows in &mut rows_of {
            rows.sort_unstable();
            rows.dedup();
        }
        let (out, kept) = evaluate_nets(&mut self.values, &self.task_rows, rows_of, snapshot.pass, false)?;
        for (net, (values, kept)) in out.iter().zip(&kept).enumerate() {
            for (&row, &v) in kept.rows.iter().zip(values) {
                let (task, cell) = self.task_cell(net, row);
                snapshot.v[task][cell] = v;
            }
        }
        snapshot.kept.value = kept_by(snapshot.pass, kept);
        Ok(())
    }

    /// Raw Z_ij(share|s) at the snapshot's parameters on the cells `cells[p]` of each pair p
    /// (in [`pairs`] order; [`crate::zlearn::z_cells`] says where an iteration reads them).
    pub fn evaluate_shares(&mut self, snapshot: &mut Snapshot, cells: &[Vec<usize>]) -> Result<()> {
        let (out, kept) = evaluate_nets(&mut self.z, &self.cell_rows, cells.to_vec(), snapshot.pass, true)?;
        for ((table, probs), kept) in snapshot.z_share.iter_mut().zip(&out).zip(&kept) {
            for (&cell, p) in kept.rows.iter().zip(probs.chunks_exact(2)) {
                table[cell] = p[SHARE];
            }
        }
        snapshot.kept.z = kept_by(snapshot.pass, kept);
        Ok(())
    }

    /// The (task, cell) of input row `row` of π/V network `net`.
    fn task_cell(&self, net: usize, row: usize) -> (usize, usize) {
        if self.compound {
            (row / self.n_cells, row % self.n_cells)
        } else {
            (net, row)
        }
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
            z: self.z.iter().map(|_| Targets::new(layout, self.n_cells, 2)).collect(),
        }
    }

    /// Every network's loss at the snapshot's parameters, in [`Agent::all`] order (None
    /// where the batch is empty). Fails on the first non-finite loss, naming the network.
    fn losses(&self, snapshot: Snapshot, targets: &AgentTargets) -> Result<Vec<Option<(f32, NetLoss)>>> {
        let n_nets = targets.policy.len() + targets.value.len() + targets.z.len();
        let Kept { policy, value, z } = snapshot.kept;
        let groups = [
            (&self.policies, &targets.policy, &self.task_rows, WEIGHTED_NLL, policy),
            (&self.values, &targets.value, &self.task_rows, SQUARED_ERROR, value),
            (&self.z, &targets.z, &self.cell_rows, WEIGHTED_NLL, z),
        ];
        let mut out = Vec::with_capacity(n_nets);
        for (nets, targets, rows, loss, kept) in groups {
            // A network without kept outputs (the plain pass) runs its own forward pass.
            let mut kept = kept.into_iter().map(Some).chain(std::iter::repeat_with(|| None));
            for (trained, t) in nets.iter().zip(targets) {
                out.push(trained.loss(t, rows, kept.next().flatten(), loss)?);
            }
        }
        Ok(out)
    }

    /// Every network's loss at the snapshot's parameters and its gradient, in
    /// [`Agent::all`] order (None where the batch is empty), without stepping. Fails on a
    /// non-finite loss, naming the network.
    pub fn gradients(
        &mut self,
        snapshot: Snapshot,
        targets: &AgentTargets,
    ) -> Result<Vec<Option<(f32, GradientsParams)>>> {
        let losses = self.losses(snapshot, targets)?;
        Ok(self
            .all_mut()
            .zip(losses)
            .map(|(trained, loss)| loss.map(|(value, loss)| (value, trained.gradients(loss))))
            .collect())
    }

    /// One RMSProp step per network with a non-empty batch (spec §6 step 5; §9.4b: an empty
    /// batch skips its network). Every loss is computed and checked first, so a non-finite
    /// one fails the update, naming the network, before any network has stepped; then each
    /// network's backward pass and step run back to back, so one network's gradients are
    /// alive at a time (running them back to back was measured no faster than apart).
    pub fn update(&mut self, snapshot: Snapshot, targets: &AgentTargets) -> Result<UpdateLosses> {
        let losses = self.losses(snapshot, targets)?;
        let mut report = UpdateLosses::default();
        let (np, nv) = (targets.policy.len(), targets.value.len());
        for (idx, (trained, loss)) in self.all_mut().zip(losses).enumerate() {
            let value = match loss {
                Some((value, loss)) => {
                    let grads = trained.gradients(loss);
                    trained.step(grads);
                    value
                }
                None => f32::NAN,
            };
            match idx {
                i if i < np => report.policy.push(value),
                i if i < np + nv => report.value.push(value),
                _ => report.z.push(value),
            }
        }
        Ok(report)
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
