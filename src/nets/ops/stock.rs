//! The ops' functions in stock Burn tensor ops, differentiated by Burn's autodiff: what
//! backends without sef's kernels run (wgpu, cuda, non-f32 tensors), and what the tests hold
//! the kernels to.

use burn::nn::Linear;
use burn::tensor::activation::{log_softmax, relu};
use burn::tensor::{Int, Tensor, TensorData};

use super::OneHotRows;

/// [`super::one_hot_mlp`]: the first layer a row lookup of its weight (the sum of the active
/// rows, x·W for a one-hot x), then bias, ReLU and the other layers.
pub fn one_hot_mlp(layers: &[Linear], rows: &OneHotRows) -> Tensor<2> {
    let input = &layers[0];
    let device = input.weight.device();
    let w = input.weight.val();
    let mut sum: Option<Tensor<2>> = None;
    for slot in 0..rows.per_row {
        let idx: Vec<i64> = rows
            .active
            .iter()
            .skip(slot)
            .step_by(rows.per_row)
            .map(|&a| a as i64)
            .collect();
        let picked = w.clone().select(
            0,
            Tensor::<1, Int>::from_data(TensorData::new(idx, [rows.len()]), &device),
        );
        sum = Some(match sum {
            Some(s) => s + picked,
            None => picked,
        });
    }
    let bias = input.bias.as_ref().expect("sef layers have a bias").val();
    let x = sum.expect("at least one active position per row") + bias.unsqueeze_dim(0);
    hidden_and_output(&layers[1..], x)
}

/// The layers after the first: ReLU on the input, then each layer, ReLU between them.
pub fn hidden_and_output(layers: &[Linear], first: Tensor<2>) -> Tensor<2> {
    layers.iter().fold(first, |x, layer| layer.forward(relu(x)))
}

/// [`super::weighted_nll`].
pub fn weighted_nll(logits: Tensor<2>, targets: Tensor<2>, samples: usize) -> Tensor<1> {
    (log_softmax(logits, 1) * targets)
        .sum()
        .neg()
        .div_scalar(samples as f32)
}

/// [`super::squared_error`]: `Σ (n·V² − 2·V·ΣR + ΣR²) / (2·samples)`, which for one sample
/// per row is the plain `Σ (R − V)² / (2·samples)`.
pub fn squared_error(values: Tensor<2>, targets: Tensor<2>, samples: usize) -> Tensor<1> {
    let count = targets.clone().narrow(1, 0, 1);
    let sum = targets.clone().narrow(1, 1, 1);
    let sum_sq = targets.narrow(1, 2, 1);
    let terms = count * values.clone().powi_scalar(2) - sum * values.mul_scalar(2.0) + sum_sq;
    terms.sum().div_scalar(2.0 * samples as f32)
}
