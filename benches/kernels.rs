//! Criterion benchmarks of sef's hot kernels on map 2 (216 free cells, one-hot length 324,
//! the paper's [256, 256] networks): the snapshot forward, a loss and its backward pass (host
//! pass, Burn graph, per sample), the RMSProp step, the rollouts, and one whole training
//! iteration. `sef bench` times whole iterations per paper case; these isolate the pieces.
//! Run: `cargo bench --bench kernels`.

use std::hint::black_box;
use std::path::PathBuf;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use criterion::{BatchSize, Criterion, criterion_group};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sef::env::{Map, N_ACTIONS};
use sef::hostmlp;
use sef::losses::{Layout, Targets, weighted_nll};
use sef::nets::{FirstLayer, Mlp, MlpConfig, OneHotRows};
use sef::optim::Tf1RmsProp;
use sef::rollout::{run_episode, sample_action};
use sef::{Method, Run, TrainConfig};

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn map2_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("configs/maps/map2.toml")
}

/// Map 2, its free cells as one-hot rows, and a policy network on the autodiff flex device.
fn setup() -> (Map, OneHotRows, Mlp, Device) {
    let map = Map::load(&map2_path()).expect("the shipped map 2 is valid");
    let rows = OneHotRows {
        active: (0..map.cells.len()).map(|c| map.onehot(c)).collect(),
        per_row: 1,
    };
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
    let (_, rows, mut net, _) = setup();
    let mut g = c.benchmark_group("training forward, 216 cells");
    // The fast path's snapshot on CPU backends: the activations are kept for the backward.
    g.bench_function("host pass", |b| {
        b.iter(|| black_box(net.with_host_layers(|layers| hostmlp::forward(layers, &rows))))
    });
    g.finish();
    // Without autodiff (as `sef eval` runs): in training the forward's graph is kept for the
    // backward pass, which the loss benchmark below includes.
    let net = net.valid();
    let mut g = c.benchmark_group("inference forward, 216 cells");
    g.bench_function("lookup first layer", |b| {
        b.iter(|| black_box(net.forward(&rows, FirstLayer::Lookup)).into_data())
    });
    g.bench_function("dense first layer", |b| {
        b.iter(|| black_box(net.forward(&rows, FirstLayer::Dense)).into_data())
    });
    g.finish();
}

fn loss_and_backward(c: &mut Criterion) {
    let (map, rows, mut net, device) = setup();
    let n = map.cells.len();
    // About one iteration of one task's policy samples at rollouts 24 early in training.
    let samples = 5000;
    let per_row = targets(Layout::PerRow, n, samples);
    let per_sample = targets(Layout::PerSample, n, samples);
    let mut g = c.benchmark_group("policy loss + backward, 5000 samples");
    g.bench_function("per row, host pass (fast path on CPU)", |b| {
        b.iter(|| {
            let acts = net.with_host_layers(|layers| hostmlp::forward(layers, &rows));
            let data = TensorData::new(acts.output().to_vec(), [n, N_ACTIONS]);
            let out = Tensor::<2>::from_data(data, &device).require_grad();
            let grads = weighted_nll(out.clone(), &per_row).backward();
            let d_out: Vec<f32> = out.grad(&grads).unwrap().into_data().try_to_vec().unwrap();
            black_box(net.with_host_layers(|layers| hostmlp::backward(layers, &rows, &acts, &d_out)))
        })
    });
    g.bench_function("per row, Burn graph (fast path on GPU)", |b| {
        b.iter(|| {
            let loss = weighted_nll(net.forward(&rows, FirstLayer::Lookup), &per_row);
            black_box(GradientsParams::from_grads(loss.backward(), &net))
        })
    });
    g.bench_function("per sample (plain path)", |b| {
        b.iter(|| {
            let loss = weighted_nll(
                net.forward(&rows.select(per_sample.rows()), FirstLayer::Dense),
                &per_sample,
            );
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
    g.bench_function("fused host loop", |b| {
        let (mut theta, mut ms) = (vec![0.01f32; n], vec![1.0f32; n]);
        b.iter(|| rms.step_host(1e-4, &mut theta, &grad, &mut ms))
    });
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
                let ep = run_episode(&map, 0, start * 7 % map.cells.len(), |cell| {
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
    for (name, fast) in [("fast path", true), ("plain path", false)] {
        // Every timed iteration is the fourth of a fresh run, so both paths are timed at the
        // same point of training (a long-lived run would move on, and the fast path's rows
        // shrink as the episodes settle).
        let fresh = || {
            let mut run = Run::new(TrainConfig {
                map: map2_path(),
                method: Method::Z,
                rollouts: 24,
                iterations: 100,
                fast,
                ..TrainConfig::default()
            })
            .expect("a valid config");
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

criterion_group!(
    kernels,
    snapshot_forward,
    loss_and_backward,
    rmsprop,
    rollouts,
    iteration
);

fn main() {
    // As `sef` runs by default: one tensor thread, freed pages kept.
    sef::host::configure(1).expect("the first configuration of this process");
    kernels();
    Criterion::default().configure_from_args().final_summary();
}
