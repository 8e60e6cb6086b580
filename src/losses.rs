//! The three losses, on targets laid out per sample (the plain reference) or summed per input
//! row (the fast path). Both layouts give the same loss and gradient: a batch of thousands of
//! samples on a few hundred cells reduces to per-(row, class) sums of the sample weights.
//!
//! Each loss comes in two forms ([`Loss`]): on Burn tensors, differentiated by autodiff (the
//! plain and graph passes), and on host memory with its gradient written out (the host pass,
//! where Burn's dozen small ops per loss cost more than the arithmetic). Tests hold the two
//! to the same values and gradients.

use std::borrow::Cow;

use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Tensor, TensorData};

/// How targets are laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// One row per sample: the network is evaluated on every sample (the reference).
    PerSample,
    /// One row per network input row, weights summed: the network is evaluated once per row.
    PerRow,
}

/// The per-row weights a loss needs, with the number of samples they came from.
#[derive(Clone, Debug)]
pub struct Targets {
    layout: Layout,
    width: usize,
    /// PerSample: the input row of every sample. PerRow: empty (rows are 0..n_rows).
    rows: Vec<usize>,
    values: Vec<f32>,
    samples: usize,
}

impl Targets {
    pub fn new(layout: Layout, n_rows: usize, width: usize) -> Self {
        let values = match layout {
            Layout::PerSample => Vec::new(),
            Layout::PerRow => vec![0.0; n_rows * width],
        };
        Targets {
            layout,
            width,
            rows: Vec::new(),
            values,
            samples: 0,
        }
    }

    /// Adds one sample at input row `row` with `(column, value)` entries.
    pub fn push(&mut self, row: usize, entries: &[(usize, f32)]) {
        let base = match self.layout {
            Layout::PerSample => {
                self.rows.push(row);
                self.values.extend(std::iter::repeat_n(0.0, self.width));
                (self.rows.len() - 1) * self.width
            }
            Layout::PerRow => row * self.width,
        };
        for &(col, v) in entries {
            self.values[base + col] += v;
        }
        self.samples += 1;
    }

    /// A policy-gradient sample: the term `weight · (−log p(class|row))`.
    pub fn push_class(&mut self, row: usize, class: usize, weight: f32) {
        self.push(row, &[(class, weight)]);
    }

    /// A value-regression sample with target `ret`, stored as (count, Σ R, Σ R²).
    pub fn push_return(&mut self, row: usize, ret: f32) {
        self.push(row, &[(0, 1.0), (1, ret), (2, ret * ret)]);
    }

    pub fn layout(&self) -> Layout {
        self.layout
    }

    pub fn samples(&self) -> usize {
        self.samples
    }

    pub fn is_empty(&self) -> bool {
        self.samples == 0
    }

    /// Input rows of the samples (PerSample layout).
    pub fn rows(&self) -> &[usize] {
        &self.rows
    }

    /// These per-row targets on the rows `rows` only (ascending): row r of the result is row
    /// `rows[r]`. Rows left out carry no sample, so the loss and its gradient are the same.
    pub fn on_rows(&self, rows: &[usize]) -> Cow<'_, Targets> {
        let w = self.width;
        let n = self.per_row().len() / w;
        debug_assert!(rows.windows(2).all(|p| p[0] < p[1]), "on_rows: rows ascending");
        if rows.len() == n {
            return Cow::Borrowed(self);
        }
        let mut kept = vec![false; n];
        let mut values = Vec::with_capacity(rows.len() * w);
        for &r in rows {
            kept[r] = true;
            values.extend_from_slice(&self.values[r * w..(r + 1) * w]);
        }
        assert!(
            (0..n).all(|r| kept[r] || self.values[r * w..(r + 1) * w].iter().all(|&v| v == 0.0)),
            "on_rows: a row with samples was left out"
        );
        Cow::Owned(Targets {
            values,
            rows: Vec::new(),
            ..*self
        })
    }

    /// The per-row sums, `[rows, width]` (PerRow layout).
    fn per_row(&self) -> &[f32] {
        assert_eq!(self.layout, Layout::PerRow, "host losses take per-row targets");
        &self.values
    }

    fn matrix(&self, device: &Device) -> Tensor<2> {
        let n = self.values.len() / self.width;
        Tensor::from_data(TensorData::new(self.values.clone(), [n, self.width]), device)
    }
}

/// Eq. (3) at θ_old for π (and eq. 10 for Z): the mean over the batch of `T · (−log p(c|x))`.
pub fn weighted_nll(logits: Tensor<2>, targets: &Targets) -> Tensor<1> {
    let w = targets.matrix(&logits.device());
    (log_softmax(logits, 1) * w)
        .sum()
        .neg()
        .div_scalar(targets.samples as f32)
}

/// Eq. (5) as the authors' code has it: `0.5 · mean (R − V(s))²`, written per row as
/// `Σ (n·V² − 2·V·ΣR + ΣR²) / (2·samples)`, which for one sample per row is the plain form.
pub fn squared_error(values: Tensor<2>, targets: &Targets) -> Tensor<1> {
    let t = targets.matrix(&values.device());
    let count = t.clone().narrow(1, 0, 1);
    let sum = t.clone().narrow(1, 1, 1);
    let sum_sq = t.narrow(1, 2, 1);
    let terms = count * values.clone().powi_scalar(2) - sum * values.mul_scalar(2.0) + sum_sq;
    terms.sum().div_scalar(2.0 * targets.samples as f32)
}

/// A loss in the two forms the passes need.
#[derive(Clone, Copy)]
pub struct Loss {
    /// On Burn tensors, for autodiff.
    pub tensor: fn(Tensor<2>, &Targets) -> Tensor<1>,
    /// On host memory (per-row targets): the loss and its gradient with respect to the outputs.
    pub host: fn(&[f32], &Targets) -> (f32, Vec<f32>),
}

pub const WEIGHTED_NLL: Loss = Loss {
    tensor: weighted_nll,
    host: weighted_nll_host,
};

pub const SQUARED_ERROR: Loss = Loss {
    tensor: squared_error,
    host: squared_error_host,
};

/// Softmax of one row of logits into `p`, stabilised by the row's maximum; returns the row's
/// log-sum-exp.
fn softmax_row(z: &[f32], p: &mut [f32]) -> f32 {
    let max = z.iter().fold(f32::NEG_INFINITY, |m, &x| m.max(x));
    let mut sum = 0.0f32;
    for (p, &x) in p.iter_mut().zip(z) {
        *p = (x - max).exp();
        sum += *p;
    }
    for p in p.iter_mut() {
        *p /= sum;
    }
    max + sum.ln()
}

/// Row-wise softmax of `[rows, width]` logits.
pub fn softmax_rows(logits: &[f32], width: usize) -> Vec<f32> {
    let mut p = vec![0.0; logits.len()];
    for (z, p) in logits.chunks_exact(width).zip(p.chunks_exact_mut(width)) {
        softmax_row(z, p);
    }
    p
}

/// [`weighted_nll`] on host memory, with `∂L/∂z_rc = (p_rc · Σ_c' T_rc' − T_rc) / samples`.
fn weighted_nll_host(logits: &[f32], targets: &Targets) -> (f32, Vec<f32>) {
    let (w, width) = (targets.per_row(), targets.width);
    let samples = targets.samples as f32;
    let mut grad = vec![0.0; logits.len()];
    let mut sum = 0.0f64;
    for ((z, t), g) in logits
        .chunks_exact(width)
        .zip(w.chunks_exact(width))
        .zip(grad.chunks_exact_mut(width))
    {
        let lse = softmax_row(z, g);
        let total: f32 = t.iter().sum();
        for ((g, &t), &z) in g.iter_mut().zip(t).zip(z) {
            sum += f64::from(t * (z - lse));
            *g = (*g * total - t) / samples;
        }
    }
    ((-sum / f64::from(samples)) as f32, grad)
}

/// [`squared_error`] on host memory, with `∂L/∂V_r = (n_r · V_r − Σ R) / samples`.
fn squared_error_host(values: &[f32], targets: &Targets) -> (f32, Vec<f32>) {
    let samples = targets.samples as f32;
    let mut sum = 0.0f64;
    let grad = values
        .iter()
        .zip(targets.per_row().chunks_exact(3))
        .map(|(&v, t)| {
            let (count, ret, ret_sq) = (t[0], t[1], t[2]);
            sum += f64::from(count * v * v - 2.0 * v * ret + ret_sq);
            (count * v - ret) / samples
        })
        .collect();
    ((sum / (2.0 * f64::from(samples))) as f32, grad)
}
