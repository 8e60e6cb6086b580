//! The per-row loss ops: eq. (3)'s weighted NLL (and eq. 10's for Z) and eq. (5)'s squared
//! error on targets summed per input row, each one pass over the rows on host memory with its
//! gradient written out in the same pass (a stock Burn loss is a dozen small ops). The op
//! keeps the gradient for its backward, which scales it by the upstream gradient.

use std::sync::Arc;

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops};

use super::HostBackend;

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

/// `−Σ T_rc · log p(c|r) / samples` with `∂L/∂z_rc = (p_rc · Σ_c' T_rc' − T_rc) / samples`.
pub fn weighted_nll(logits: &[f32], targets: &[f32], width: usize, samples: usize) -> (f32, Vec<f32>) {
    let samples = samples as f32;
    let mut grad = vec![0.0; logits.len()];
    let mut sum = 0.0f64;
    for ((z, t), g) in logits
        .chunks_exact(width)
        .zip(targets.chunks_exact(width))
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

/// `Σ (n·V² − 2·V·ΣR + ΣR²) / (2·samples)` over rows of targets (n, ΣR, ΣR²), with
/// `∂L/∂V_r = (n_r · V_r − ΣR_r) / samples`.
pub fn squared_error(values: &[f32], targets: &[f32], samples: usize) -> (f32, Vec<f32>) {
    let samples = samples as f32;
    let mut sum = 0.0f64;
    let grad = values
        .iter()
        .zip(targets.chunks_exact(3))
        .map(|(&v, t)| {
            let (count, ret, ret_sq) = (t[0], t[1], t[2]);
            sum += f64::from(count * v * v - 2.0 * v * ret + ret_sq);
            (count * v - ret) / samples
        })
        .collect();
    ((sum / (2.0 * f64::from(samples))) as f32, grad)
}

/// A loss op's backward: the gradient with respect to its input, computed with the loss,
/// times the upstream gradient of the scalar loss.
#[derive(Debug)]
pub(super) struct LossBackward;

/// The input gradient of a loss and the input's shape.
#[derive(Clone, Debug)]
pub(super) struct LossGrad {
    pub grad: Arc<Vec<f32>>,
    pub shape: Vec<usize>,
}

impl<B: HostBackend> Backward<B, 1> for LossBackward {
    type State = LossGrad;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let upstream = grads.consume::<B>(&ops.node);
        let [Some(input)] = ops.parents else { return };
        let scale = B::host(&upstream)[0];
        let device = B::host_device(&upstream);
        let grad = Arc::unwrap_or_clone(ops.state.grad)
            .into_iter()
            .map(|g| g * scale)
            .collect();
        grads.register::<B>(input.id, B::from_host(grad, &ops.state.shape, &device));
    }
}
