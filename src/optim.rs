//! Optimizers: TF1's RMSProp as the authors ran it (spec §6), and Burn's own as a choice.

use burn::optim::{LearningRate, ModuleOptimizer, Optimizer, RecordState, RmsPropConfig, StateSink, StateSource};
use burn::tensor::{DType, Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::backend::is_host;
use crate::cpu::with_avx512;

/// TF1 `tf.train.RMSPropOptimizer` with momentum 0, not centered:
/// `ms ← ρ·ms + (1−ρ)·g²;  θ ← θ − lr·g / sqrt(ms + ε)`, with `ms` starting at 1.0.
/// (Burn's and PyTorch's RMSProp start `ms` at 0 and put ε outside the root: much larger
/// first steps.)
#[derive(Clone, Debug)]
pub struct Tf1RmsProp {
    pub decay: f32,
    pub epsilon: f32,
    pub initial_mean_square: f32,
}

impl Default for Tf1RmsProp {
    fn default() -> Self {
        Tf1RmsProp {
            decay: 0.9,
            epsilon: 1e-10,
            initial_mean_square: 1.0,
        }
    }
}

/// The running mean of squared gradients of one parameter.
#[derive(Clone)]
pub struct MeanSquare<const D: usize> {
    pub ms: Tensor<D>,
}

impl<const D: usize> RecordState for MeanSquare<D> {
    fn state_flatten(&self, prefix: &str, out: &mut StateSink) {
        out.push_tensor(prefix, "ms", self.ms.clone().into_data());
    }

    fn state_unflatten(prefix: &str, src: &mut StateSource, device: &Device) -> Option<Self> {
        Some(MeanSquare {
            ms: Tensor::from_data(src.take_tensor(prefix, "ms")?, device),
        })
    }
}

/// Mean squares below f32's normal range are flushed to zero. A parameter that gets no
/// gradient (the first layer's rows of walls and unvisited cells) has its `ms` decay as 0.9^t
/// from 1.0, which is subnormal from t ≈ 830 to 985; x86 computes on subnormals through
/// microcode, and map 2 iterations took twice as long there (measured: median 40 vs 20
/// ms/it). θ is unchanged by the flush: `ms + ε` with ε = 1e-10 rounds to ε for any
/// ms < 3e-18. TF1, which the authors ran, flushes subnormals to zero on CPU as well (its
/// thread pools and op kernels run with flush-to-zero set).
const SUBNORMAL_BELOW: f32 = f32::MIN_POSITIVE;

impl Tf1RmsProp {
    /// The update as Burn tensor ops: ten elementwise passes, each allocating its output.
    /// Used on GPU backends, where a host round trip would cost more than it saves.
    pub fn step_tensor_ops<const D: usize>(
        &self,
        lr: f32,
        theta: Tensor<D>,
        grad: Tensor<D>,
        ms: Tensor<D>,
    ) -> [Tensor<D>; 2] {
        let ms = ms.mul_scalar(self.decay) + grad.clone().powi_scalar(2).mul_scalar(1.0 - self.decay);
        let ms = ms.clone().mask_fill(ms.lower_elem(SUBNORMAL_BELOW), 0.0);
        let update = grad.div(ms.clone().add_scalar(self.epsilon).sqrt()).mul_scalar(lr);
        [theta - update, ms]
    }

    /// The same update as one loop over host memory (CPU backends): the same operations in
    /// the same order per element, so the results are identical to [`Self::step_tensor_ops`].
    pub fn step_host(&self, lr: f32, theta: &mut [f32], grad: &[f32], ms: &mut [f32]) {
        assert!(
            theta.len() == grad.len() && grad.len() == ms.len(),
            "step_host: lengths differ"
        );
        with_avx512(
            #[inline(always)]
            || self.step_host_loop(lr, theta, grad, ms),
        );
    }

    #[inline(always)]
    fn step_host_loop(&self, lr: f32, theta: &mut [f32], grad: &[f32], ms: &mut [f32]) {
        // Most gradients are exactly +0: the first layer's rows of cells outside the batch,
        // the weights of units no live row activated (map 2, `z`: 79% of the elements, 58% in
        // whole runs of 16). There the update is `ms ← ρ·ms` and the flush, and θ keeps its
        // bits (θ − (+0/√(ms+ε))·lr = θ), so a run of zeros skips the root and the division.
        const RUN: usize = 16;
        let skip = self.skips_zero_gradients(lr);
        let whole = theta.len() - theta.len() % RUN;
        let (theta, theta_tail) = theta.split_at_mut(whole);
        let (grad, grad_tail) = grad.split_at(whole);
        let (ms, ms_tail) = ms.split_at_mut(whole);
        let runs = theta
            .chunks_exact_mut(RUN)
            .zip(grad.chunks_exact(RUN))
            .zip(ms.chunks_exact_mut(RUN));
        for ((t, g), m) in runs {
            if skip && g.iter().fold(0, |bits, g| bits | g.to_bits()) == 0 {
                self.decay(m);
            } else {
                self.update(lr, t, g, m);
            }
        }
        self.update(lr, theta_tail, grad_tail, ms_tail);
    }

    /// Whether a +0 gradient provably leaves θ's bits as they are and makes `ms` exactly
    /// `ρ·ms` before the flush: with ms ≥ 0 (ρ in [0, 1], ms starting ≥ 0), √(ms + ε) > 0
    /// (ε > 0) and a finite lr ≥ 0, the step is θ − (+0) = θ, and ρ·ms + (+0) = ρ·ms up to
    /// the sign of a zero, which the flush makes +0 either way.
    fn skips_zero_gradients(&self, lr: f32) -> bool {
        (0.0..=1.0).contains(&self.decay)
            && self.epsilon > 0.0
            && self.initial_mean_square >= 0.0
            && lr.is_finite()
            && lr >= 0.0
    }

    /// The full update, element by element.
    #[inline(always)]
    fn update(&self, lr: f32, theta: &mut [f32], grad: &[f32], ms: &mut [f32]) {
        let (rho, eps) = (self.decay, self.epsilon);
        for ((t, &g), m) in theta.iter_mut().zip(grad).zip(ms.iter_mut()) {
            *m = *m * rho + g * g * (1.0 - rho);
            *m = if *m < SUBNORMAL_BELOW { 0.0 } else { *m };
            *t -= g / (*m + eps).sqrt() * lr;
        }
    }

    /// The update for a zero gradient: the mean square decays (and is flushed), θ stays.
    #[inline(always)]
    fn decay(&self, ms: &mut [f32]) {
        for m in ms {
            *m *= self.decay;
            *m = if *m < SUBNORMAL_BELOW { 0.0 } else { *m };
        }
    }
}

impl Optimizer for Tf1RmsProp {
    type State<const D: usize> = MeanSquare<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<MeanSquare<D>>,
    ) -> (Tensor<D>, Option<MeanSquare<D>>) {
        let device = tensor.device();
        let ms = match state {
            Some(s) => s.ms,
            None => Tensor::full(tensor.shape(), self.initial_mean_square, &device),
        };
        let lr = lr as f32;
        // Half-precision tensors (an exported model) take the generic path.
        let host = is_host(&device)
            && [tensor.dtype(), grad.dtype(), ms.dtype()]
                .iter()
                .all(|d| *d == DType::F32);
        let [theta, ms] = if host {
            // In place where the buffers are not shared (Burn copies them otherwise).
            let (mut theta, g, mut m) = (tensor.into_data(), grad.into_data(), ms.into_data());
            let slice = "f32 checked above";
            self.step_host(
                lr,
                theta.as_mut_slice().expect(slice),
                g.as_slice().expect(slice),
                m.as_mut_slice().expect(slice),
            );
            [Tensor::from_data(theta, &device), Tensor::from_data(m, &device)]
        } else {
            self.step_tensor_ops(lr, tensor, grad, ms)
        };
        (theta, Some(MeanSquare { ms }))
    }

    fn to_device<const D: usize>(state: MeanSquare<D>, device: &Device) -> MeanSquare<D> {
        MeanSquare {
            ms: state.ms.to_device(device),
        }
    }
}

/// Which optimizer every network uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OptimizerKind {
    /// TF1 RMSProp with the authors' settings (the default).
    Tf1Rmsprop,
    /// Burn's `RmsPropConfig` with its defaults (α 0.99, momentum 0.9, ε 1e-5, ms from 0).
    BurnRmsprop,
}

impl OptimizerKind {
    pub fn build(self) -> ModuleOptimizer {
        match self {
            OptimizerKind::Tf1Rmsprop => ModuleOptimizer::from(Tf1RmsProp::default()),
            OptimizerKind::BurnRmsprop => RmsPropConfig::new().init(),
        }
    }
}
