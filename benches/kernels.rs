//! Criterion benchmarks of sef's hot kernels on map 2 (216 free cells, one-hot length 324,
//! the paper's [256, 256] networks): the snapshot forward, a loss and its backward pass (sef's
//! ops, the same function in stock Burn ops, the per-sample reference), the RMSProp step, the
//! rollouts, and one whole training iteration. `sef bench` times whole iterations per paper case; these isolate the pieces.
//! Run: `cargo bench --bench kernels`.

use std::hint::black_box;
use std::path::PathBuf;
use std::sync::Arc;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use criterion::{BatchSize, Criterion, criterion_group};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sef::env::{Map, N_ACTIONS, Rules};
use sef::losses::{Layout, Targets, weighted_nll};
use sef::nets::ops::stock;
use sef::nets::{Mlp, MlpConfig, OneHotRows};
use sef::optim::Tf1RmsProp;
use sef::rollout::{run_episode, sample_action};
use sef::{Method, Run, TrainConfig};

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn map2_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("configs/maps/map2.toml")
}

/// Map 2, its free cells as one-hot rows, and a policy network on the autodiff flex device.
fn setup() -> (Map, Arc<OneHotRows>, Mlp, Device) {
    let map = Map::load(&map2_path()).expect("the shipped map 2 is valid");
    let rows = Arc::new(OneHotRows {
        active: (0..map.cells.len()).map(|c| map.onehot(c)).collect(),
        per_row: 1,
    });
    let device = Device::flex().autodiff();
    let net = MlpConfig {
        d_input: map.size_m(),
        hidden: vec![256, 256],
        d_output: N_ACTIONS,
    }
    .init(&device, &mut ChaCha8Rng::seed_from_u64(1));
    (map, rows, net, device)
}

/// Policy-gradient targets of `samples` random (cell, action, weight) samples, per row or
/// per sample.
fn targets(layout: Layout, n_cells: usize, samples: usize) -> Targets {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut t = Targets::new(layout, n_cells, N_ACTIONS);
    let mut rows = Vec::with_capacity(samples);
    for _ in 0..samples {
        let cell = rng.random_range(0..n_cells);
        rows.push(cell);
        t.push_class(cell, rng.random_range(0..N_ACTIONS), rng.random_range(-1.0..1.0));
    }
    t
}

fn snapshot_forward(c: &mut Criterion) {
    let (_, rows, net, _) = setup();
    let mut g = c.benchmark_group("training forward, 216 cells");
    // The snapshot under autodiff: the MLP op keeps its activations for the backward.
    g.bench_function("MLP op", |b| b.iter(|| black_box(net.forward(&rows)).into_data()));
    g.bench_function("stock ops, lookup first layer", |b| {
        b.iter(|| black_box(stock::one_hot_mlp(&net.layers, &rows)).into_data())
    });
    g.finish();
    // Without autodiff (inference).
    let net = net.valid();
    let mut g = c.benchmark_group("inference forward, 216 cells");
    g.bench_function("MLP op", |b| b.iter(|| black_box(net.forward(&rows)).into_data()));
    g.bench_function("stock ops, lookup first layer", |b| {
        b.iter(|| black_box(stock::one_hot_mlp(&net.layers, &rows)).into_data())
    });
    g.bench_function("reference, dense first layer", |b| {
        b.iter(|| black_box(net.forward_reference(&rows)).into_data())
    });
    g.finish();
}

fn loss_and_backward(c: &mut Criterion) {
    let (map, rows, net, device) = setup();
    let n = map.cells.len();
    // About one iteration of one task's policy samples at rollouts 24 early in training.
    let samples = 5000;
    let per_row = targets(Layout::PerRow, n, samples);
    let per_sample = targets(Layout::PerSample, n, samples);
    let mut g = c.benchmark_group("policy loss + backward, 5000 samples");
    g.bench_function("per row, sef's ops (training on CPU)", |b| {
        b.iter(|| {
            let loss = weighted_nll(net.forward(&rows), &per_row);
            black_box(GradientsParams::from_grads(loss.backward(), &net))
        })
    });
    g.bench_function("per row, stock ops (training on GPU backends)", |b| {
        b.iter(|| {
            let targets = per_row.matrix(&device);
            let loss = stock::weighted_nll(stock::one_hot_mlp(&net.layers, &rows), targets, samples);
            black_box(GradientsParams::from_grads(loss.backward(), &net))
        })
    });
    g.bench_function("per sample (the reference)", |b| {
        b.iter(|| {
            let loss = weighted_nll(net.forward_reference(&rows.select(per_sample.rows())), &per_sample);
            black_box(GradientsParams::from_grads(loss.backward(), &net))
        })
    });
    g.finish();
}

fn rmsprop(c: &mut Criterion) {
    let (_, _, net, _) = setup();
    let n: usize = net.num_params();
    let rms = Tf1RmsProp::default();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let grad: Vec<f32> = (0..n).map(|_| rng.random_range(-0.1..0.1)).collect();
    let device = Device::flex();
    let tensor = |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v.to_vec(), [n]), &device);
    let mut g = c.benchmark_group(format!("TF1 RMSProp step, {n} parameters"));
    // As in a map 2 `z` run: 58% of the gradient's elements in whole runs of 16 zeros.
    let sparse: Vec<f32> = grad
        .iter()
        .enumerate()
        .map(|(i, &g)| if (i / 16) % 50 < 29 { 0.0 } else { g })
        .collect();
    for (name, grad) in [("fused host loop", &grad), ("fused host loop, 58% zero runs", &sparse)] {
        g.bench_function(name, |b| {
            let (mut theta, mut ms) = (vec![0.01f32; n], vec![1.0f32; n]);
            b.iter(|| rms.step_host(1e-4, &mut theta, grad, &mut ms))
        });
    }
    g.bench_function("tensor ops", |b| {
        b.iter_batched(
            || (tensor(&vec![0.01; n]), tensor(&grad), tensor(&vec![1.0; n])),
            |(theta, g, ms)| black_box(rms.step_tensor_ops(1e-4, theta, g, ms)),
            BatchSize::LargeInput,
        )
    });
    g.finish();
}

fn rollouts(c: &mut Criterion) {
    let (map, ..) = setup();
    let uniform = vec![[1.0 / N_ACTIONS as f32; N_ACTIONS]; map.cells.len()];
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    c.bench_function("24 episodes of task 0 on map 2, uniform policy", |b| {
        b.iter(|| {
            let mut steps = 0;
            for start in 0..24 {
                let ep = run_episode(&map, &Rules::default(), 0, start * 7 % map.cells.len(), |cell| {
                    sample_action(&uniform[cell], &mut rng)
                });
                steps += ep.len();
            }
            black_box(steps)
        })
    });
}

fn iteration(c: &mut Criterion) {
    let mut g = c.benchmark_group("iteration, map 2, z, rollouts 24");
    g.sample_size(20);
    for (name, layout) in [("training", Layout::PerRow), ("reference", Layout::PerSample)] {
        // Every timed iteration is the fourth of a fresh run, so both are timed at the same
        // point of training (a long-lived run would move on, and training's rows shrink as
        // the episodes settle).
        let fresh = || {
            let mut run = Run::new(TrainConfig {
                map: map2_path(),
                method: Method::Z,
                rollouts: 24,
                iterations: 100,
                ..TrainConfig::default()
            })
            .expect("a valid config");
            run.layout = layout;
            for _ in 0..3 {
                run.step().expect("a finite iteration");
            }
            run
        };
        g.bench_function(name, |b| {
            b.iter_batched_ref(
                fresh,
                |run| run.step().expect("a finite iteration"),
                BatchSize::PerIteration,
            )
        });
    }
    g.finish();
}

/// The fixed cost of one training step through Burn's graph, on a network so small that
/// its arithmetic is nothing: the MLP op's node, the loss op's node, `backward()`, the
/// gradients' move into `GradientsParams` and the optimizer's step with the parameters'
/// re-registration as graph leaves.
fn step_overhead(c: &mut Criterion) {
    let device = Device::flex().autodiff();
    let mut net = Some(
        MlpConfig {
            d_input: 8,
            hidden: vec![4, 4],
            d_output: N_ACTIONS,
        }
        .init(&device, &mut ChaCha8Rng::seed_from_u64(5)),
    );
    let rows = Arc::new(OneHotRows {
        active: (0..8).collect(),
        per_row: 1,
    });
    let mut targets = Targets::new(Layout::PerRow, 8, N_ACTIONS);
    for r in 0..8 {
        targets.push_class(r, r % N_ACTIONS, 0.5);
    }
    let mut optim = sef::optim::OptimizerKind::Tf1Rmsprop.build();
    c.bench_function("one training step of a tiny network (fixed cost)", |b| {
        b.iter(|| {
            let n = net.take().expect("the network");
            let loss = weighted_nll(n.forward(&rows), &targets);
            let grads = GradientsParams::from_grads(loss.backward(), &n);
            net = Some(optim.step(0.005, n, grads));
        })
    });
}

criterion_group!(
    kernels,
    step_overhead,
    snapshot_forward,
    loss_and_backward,
    rmsprop,
    rollouts,
    iteration
);

fn main() {
    // As `sef` runs by default: one tensor thread, freed pages kept.
    sef::cpu::configure(1).expect("the first configuration of this process");
    kernels();
    Criterion::default().configure_from_args().final_summary();
}
