//! The networks of spec §5 as one Burn module: an MLP on a one-hot input.
//!
//! Every network of SEF is `one-hot input -> FC + ReLU (x hidden) -> FC out`: the task policy
//! π_k (out 8, softmax), the value V_k (out 1), the pair sharing agent Z_ij (out 2: non-share,
//! share) and Baseline-2's compound policy and value on [state one-hot ‖ task one-hot]. They
//! differ only in sizes, so they are one type, [`Mlp`], with the role given by its config.

use burn::module::{Module, Param, ParamId, ParamMapper};
use burn::nn::{Linear, Relu};
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::hostmlp;

/// Shape of one network.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MlpConfig {
    /// One-hot input length (size_m, or size_m + N for Baseline-2).
    pub d_input: usize,
    /// Hidden layer widths: the paper's `[256, 256]`, the authors' code `[256]`.
    pub hidden: Vec<usize>,
    pub d_output: usize,
}

/// Which inputs are hot, row by row: every row has the same number `per_row` of active
/// positions (1 for a state one-hot, 2 for [state ‖ task]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OneHotRows {
    pub active: Vec<usize>,
    pub per_row: usize,
}

impl OneHotRows {
    pub fn len(&self) -> usize {
        self.active.len() / self.per_row
    }

    pub fn is_empty(&self) -> bool {
        self.active.is_empty()
    }

    /// The rows listed in `rows`, in that order (rows may repeat).
    pub fn select(&self, rows: &[usize]) -> OneHotRows {
        let p = self.per_row;
        let active = rows
            .iter()
            .flat_map(|&r| self.active[r * p..(r + 1) * p].iter().copied())
            .collect();
        OneHotRows { active, per_row: p }
    }
}

/// How the first layer meets its one-hot input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FirstLayer {
    /// The plain product of a dense one-hot matrix with the weight (the reference).
    Dense,
    /// A row lookup of the weight matrix: the same function, without the zeros.
    Lookup,
}

#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    activation: Relu,
}

/// A parameter moved out of its tensor into host memory, with what puts it back as it was.
struct HostParam<const D: usize> {
    id: ParamId,
    mapper: ParamMapper<Tensor<D>>,
    require_grad: bool,
    data: TensorData,
}

impl<const D: usize> HostParam<D> {
    fn take(param: Param<Tensor<D>>) -> Self {
        let (id, tensor, mapper) = param.consume();
        HostParam {
            id,
            mapper,
            require_grad: tensor.is_require_grad(),
            data: tensor.into_data(),
        }
    }

    fn slice(&self) -> &[f32] {
        self.data.as_slice::<f32>().expect("host layers are f32")
    }

    fn restore(self, device: &Device) -> Param<Tensor<D>> {
        let tensor = Tensor::<D>::from_data(self.data, device);
        let tensor = if self.require_grad {
            tensor.require_grad()
        } else {
            tensor
        };
        Param::from_mapped_value(self.id, tensor, self.mapper)
    }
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
        Mlp {
            layers,
            activation: Relu::new(),
        }
    }
}

impl Mlp {
    /// Moves the layers out, leaving an empty network behind.
    pub fn take(&mut self) -> Mlp {
        Mlp {
            layers: std::mem::take(&mut self.layers),
            activation: Relu::new(),
        }
    }

    /// Runs `f` on the parameters' host memory (CPU backends, f32), layer by layer. The
    /// buffers move out of their tensors and back, so nothing is copied while no other
    /// tensor shares them.
    pub fn with_host_layers<R>(&mut self, f: impl FnOnce(&[hostmlp::Layer]) -> R) -> R {
        let device = self.layers[0].weight.device();
        let parts: Vec<_> = std::mem::take(&mut self.layers)
            .into_iter()
            .map(|l| {
                (
                    HostParam::take(l.weight),
                    HostParam::take(l.bias.expect("sef layers have a bias")),
                )
            })
            .collect();
        let views: Vec<hostmlp::Layer> = parts
            .iter()
            .map(|(w, b)| hostmlp::Layer {
                weight: w.slice(),
                bias: b.slice(),
                fan_in: w.data.shape()[0],
                fan_out: w.data.shape()[1],
            })
            .collect();
        let out = f(&views);
        drop(views);
        self.layers = parts
            .into_iter()
            .map(|(w, b)| Linear {
                weight: w.restore(&device),
                bias: Some(b.restore(&device)),
            })
            .collect();
        out
    }

    /// Raw outputs (logits for π and Z, the value for V) for the given one-hot rows.
    pub fn forward(&self, rows: &OneHotRows, first: FirstLayer) -> Tensor<2> {
        let input = &self.layers[0];
        let device = input.weight.device();
        let mut x = match first {
            FirstLayer::Dense => {
                let d_input = input.weight.dims()[0];
                let mut dense = vec![0.0f32; rows.len() * d_input];
                for (i, &a) in rows.active.iter().enumerate() {
                    dense[(i / rows.per_row) * d_input + a] = 1.0;
                }
                input.forward(Tensor::<2>::from_data(
                    TensorData::new(dense, [rows.len(), d_input]),
                    &device,
                ))
            }
            FirstLayer::Lookup => {
                // x·W for a one-hot x is the sum of the active rows of W.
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
                sum.expect("at least one active position per row") + bias.unsqueeze_dim(0)
            }
        };
        for layer in &self.layers[1..] {
            x = layer.forward(self.activation.forward(x));
        }
        x
    }
}
