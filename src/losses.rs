//! The losses' targets, summed per input row (training) or laid out per sample (the
//! reference). Both layouts give the same loss and gradient: a batch of thousands of samples
//! on a few hundred cells reduces to per-(row, class) sums of the sample weights, and the
//! network is evaluated once per row instead of once per sample.

use std::borrow::Cow;

use burn::tensor::{Device, Tensor, TensorData};

use crate::nets::ops;

/// How targets are laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// One row per network input row, weights summed: the network is evaluated once per row
    /// (training).
    PerRow,
    /// One row per sample: the network is evaluated on every sample (the reference).
    PerSample,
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
        assert_eq!(self.layout, Layout::PerRow, "on_rows: per-row targets");
        let n = self.values.len() / w;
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

    /// The targets as a matrix: `[rows, width]` per row, `[samples, width]` per sample.
    pub fn matrix(&self, device: &Device) -> Tensor<2> {
        let n = self.values.len() / self.width;
        Tensor::from_data(TensorData::new(self.values.clone(), [n, self.width]), device)
    }
}

/// A loss on a network's outputs and its targets.
pub type Loss = fn(Tensor<2>, &Targets) -> Tensor<1>;

/// Eq. (3) at θ_old for π (and eq. 10 for Z): the mean over the batch of `T · (−log p(c|x))`;
/// sef's loss op on per-row targets, stock Burn ops on per-sample ones (the reference).
pub fn weighted_nll(logits: Tensor<2>, targets: &Targets) -> Tensor<1> {
    let t = targets.matrix(&logits.device());
    match targets.layout {
        Layout::PerRow => ops::weighted_nll(logits, t, targets.samples),
        Layout::PerSample => ops::stock::weighted_nll(logits, t, targets.samples),
    }
}

/// Eq. (5) as the authors' code has it: `0.5 · mean (R − V(s))²`, on targets (count, Σ R,
/// Σ R²) per row; sef's loss op on per-row targets, stock Burn ops on per-sample ones.
pub fn squared_error(values: Tensor<2>, targets: &Targets) -> Tensor<1> {
    let t = targets.matrix(&values.device());
    match targets.layout {
        Layout::PerRow => ops::squared_error(values, t, targets.samples),
        Layout::PerSample => ops::stock::squared_error(values, t, targets.samples),
    }
}
