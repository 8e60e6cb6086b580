//! The networks of spec §5 as one Burn module: an MLP on a one-hot input, trained through
//! sef's own Burn ops ([`ops`]).
//!
//! Every network of SEF is `one-hot input -> FC + ReLU (x hidden) -> FC out`: the task policy
//! π_k (out 8, softmax), the value V_k (out 1), the pair sharing agent Z_ij (out 2: non-share,
//! share) and Baseline-2's compound policy and value on [state one-hot ‖ task one-hot]. They
//! differ only in sizes, so they are one type, [`Mlp`], with the role given by its config.

pub mod ops;

use std::sync::Arc;

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::{Device, Tensor, TensorData};
use rand::Rng;
use serde::{Deserialize, Serialize};

pub use ops::OneHotRows;

/// Shape of one network.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MlpConfig {
    /// One-hot input length (size_m, or size_m + N for Baseline-2).
    pub d_input: usize,
    /// Hidden layer widths: the paper's `[256, 256]`, the authors' code `[256]`.
    pub hidden: Vec<usize>,
    pub d_output: usize,
}

#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
}

impl MlpConfig {
    /// A network with U(±1/√fan_in) weights and biases (the authors' TF init, and Burn's
    /// `Linear` default) drawn from `rng`, so the same seed gives the same network.
    pub fn init(&self, device: &Device, rng: &mut impl Rng) -> Mlp {
        let mut sizes = vec![self.d_input];
        sizes.extend(&self.hidden);
        sizes.push(self.d_output);
        let layers = sizes
            .windows(2)
            .map(|w| {
                let (fan_in, fan_out) = (w[0], w[1]);
                let bound = 1.0 / (fan_in as f32).sqrt();
                let mut uniform = |n: usize| (0..n).map(|_| rng.random_range(-bound..bound)).collect::<Vec<f32>>();
                let weight =
                    Tensor::<2>::from_data(TensorData::new(uniform(fan_in * fan_out), [fan_in, fan_out]), device);
                let bias = Tensor::<1>::from_data(TensorData::new(uniform(fan_out), [fan_out]), device);
                Linear {
                    weight: Param::from_tensor(weight),
                    bias: Some(Param::from_tensor(bias)),
                }
            })
            .collect();
        Mlp { layers }
    }
}

impl Mlp {
    /// Moves the layers out, leaving an empty network behind.
    pub fn take(&mut self) -> Mlp {
        Mlp {
            layers: std::mem::take(&mut self.layers),
        }
    }

    /// Raw outputs (logits for π and Z, the value for V) on the one-hot `rows`, through the
    /// MLP op: one autodiff node for the whole network.
    pub fn forward(&self, rows: &Arc<OneHotRows>) -> Tensor<2> {
        ops::one_hot_mlp(&self.layers, rows)
    }

    /// The same outputs as the plain computation: a dense one-hot matrix times the first
    /// weight, through Burn's `Linear` and ReLU (the reference the tests and `sef bench`
    /// compare [`Mlp::forward`] with).
    pub fn forward_reference(&self, rows: &OneHotRows) -> Tensor<2> {
        let input = &self.layers[0];
        let d_input = input.weight.dims()[0];
        let mut dense = vec![0.0f32; rows.len() * d_input];
        for (i, &a) in rows.active.iter().enumerate() {
            dense[(i / rows.per_row) * d_input + a] = 1.0;
        }
        let x = input.forward(Tensor::<2>::from_data(
            TensorData::new(dense, [rows.len(), d_input]),
            &input.weight.device(),
        ));
        ops::stock::hidden_and_output(&self.layers[1..], x)
    }
}
