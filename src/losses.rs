//! The three losses, on targets laid out per sample (the plain reference) or summed per input
//! row (the fast path). Both layouts give the same loss and gradient: a batch of thousands of
//! samples on a few hundred cells reduces to per-(row, class) sums of the sample weights.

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
