//! Computations held to each other: sef's ops against the same functions in stock Burn
//! ops under autodiff, training's update against the per-sample reference, and backends
//! against each other.

use std::sync::Arc;

use burn::optim::GradientsParams;
use burn::tensor::{DType, Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use sef::agent::{Agent, AgentTargets, Kind, Pending};
use sef::losses::Layout;
use sef::nets::ops::{self, stock};
use sef::nets::{Mlp, MlpConfig, OneHotRows};
use sef::{Backend, Method, Run, TrainConfig};

fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

/// Every parameter's gradient in `grads`, layer by layer (weight, then bias as one row).
fn grads_of(net: &sef::nets::Mlp, grads: &GradientsParams) -> Vec<Vec<f32>> {
    net.layers
        .iter()
        .flat_map(|l| {
            [
                grads.get::<2>(l.weight.id).unwrap(),
                grads.get::<1>(l.bias.as_ref().unwrap().id).unwrap().unsqueeze_dim(0),
            ]
        })
        .map(|g: Tensor<2>| g.into_data().try_to_vec::<f32>().unwrap())
        .collect()
}

/// The largest difference of two gradients, against the tolerance `rel` of the larger's scale.
fn assert_same_gradient(a: &[f32], b: &[f32], rel: f32, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    let scale = b.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    let diff = a.iter().zip(b).fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
    assert!(
        diff <= rel * scale.max(1e-3),
        "{what}: gradient differs by {diff} (scale {scale})"
    );
}

/// Training's update (per-row targets through sef's ops) against the per-sample reference
/// (dense one-hot product, stock Burn losses, one row per sample), on the same batch, for
/// every network of every method: the snapshot's tables, the losses and every gradient.
fn training_equals_reference(backend: Backend) {
    for method in Method::ALL {
        let config = TrainConfig {
            map: super::common::repo("configs/maps/map2.toml"),
            method,
            rollouts: 4,
            iterations: 3,
            hidden: vec![64, 64],
            backend,
            ..TrainConfig::default()
        };
        let mut run = Run::new(config).unwrap();
        // Warm the networks up so Z and π are not at their init.
        run.step().unwrap();
        run.step().unwrap();
        let agent: &mut Agent = &mut run.agent;
        let mut training_targets = agent.targets(Layout::PerRow);
        let mut reference_targets = agent.targets(Layout::PerSample);
        // The same random batch into both layouts: π and Z get weighted classes, V returns.
        // Rows are drawn from half the cells, so the MLP op also skips rows without samples.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n_cells = run.map.cells.len();
        let n_task_rows = agent.n_task_rows();
        let policy = training_targets
            .policy
            .iter_mut()
            .zip(reference_targets.policy.iter_mut())
            .map(|p| (p, n_task_rows, 8));
        let z = training_targets
            .z
            .iter_mut()
            .zip(reference_targets.z.iter_mut())
            .map(|p| (p, n_cells, 2));
        for ((ft, pt), rows, classes) in policy.chain(z) {
            for _ in 0..500 {
                let (row, class, w) = (
                    rng.random_range(0..rows / 2),
                    rng.random_range(0..classes),
                    rng.random_range(-1.0..1.0),
                );
                ft.push_class(row, class, w);
                pt.push_class(row, class, w);
            }
        }
        for (ft, pt) in training_targets.value.iter_mut().zip(&mut reference_targets.value) {
            for _ in 0..500 {
                let (row, r) = (rng.random_range(0..n_task_rows / 2), rng.random_range(-1.0..1.0));
                ft.push_return(row, r);
                pt.push_return(row, r);
            }
        }
        // V and Z are evaluated on the rows with targets only, as an iteration does: the cells
        // of each task whose (task, cell) row is in the first half, and every pair's first
        // half of the cells.
        let n_tasks = run.map.n_tasks();
        let value_cells: Vec<Vec<usize>> = (0..n_tasks)
            .map(|k| (0..n_cells).filter(|&c| agent.row(k, c) < n_task_rows / 2).collect())
            .collect();
        let z_cells = vec![(0..n_cells / 2).collect::<Vec<usize>>(); agent.z.len()];
        // Each computation's tables (π everywhere, V and Z(share) where evaluated) and
        // gradients.
        let mut gradients = |layout: Layout, targets: &AgentTargets| {
            let mut snapshot = agent.snapshot(layout).unwrap();
            agent.evaluate(&mut snapshot, &value_cells, &z_cells).unwrap();
            let v = value_cells
                .iter()
                .enumerate()
                .flat_map(|(k, cells)| cells.iter().map(move |&c| (k, c)));
            let z = z_cells
                .iter()
                .enumerate()
                .flat_map(|(p, cells)| cells.iter().map(move |&c| (p, c)));
            let tables: Vec<f32> = (snapshot.pi.iter().flatten().flatten().copied())
                .chain(v.map(|(k, c)| snapshot.v[k][c]))
                .chain(z.map(|(p, c)| snapshot.z_share[p][c]))
                .collect();
            assert!(
                tables.iter().all(|x| x.is_finite()),
                "{method} {layout:?}: tables evaluated"
            );
            let kinds = [
                (Kind::Policy, &targets.policy),
                (Kind::Value, &targets.value),
                (Kind::Z, &targets.z),
            ];
            let gradients: Vec<Option<Pending>> = agent
                .groups()
                .iter()
                .zip(kinds)
                .flat_map(|(nets, (kind, t))| nets.backward(nets.losses(snapshot.take_kept(kind), t).unwrap()))
                .collect();
            (tables, gradients)
        };
        let (reference_tables, reference) = gradients(Layout::PerSample, &reference_targets);
        let (tables, training) = gradients(Layout::PerRow, &training_targets);
        assert_same_gradient(&tables, &reference_tables, 1e-5, &format!("{method} snapshot tables"));
        for (trained, (t, r)) in agent.all().zip(training.iter().zip(&reference)) {
            let name = &trained.name;
            let (Some(Pending::Gradient(tv, tg)), Some(Pending::Gradient(rv, rg))) = (t, r) else {
                panic!("{method} {name}: no gradient");
            };
            assert!(close(*tv, *rv, 1e-5), "{method} {name}: loss {tv} vs {rv}");
            for (gt, gr) in grads_of(&trained.net, tg).iter().zip(grads_of(&trained.net, rg)) {
                assert_same_gradient(gt, &gr, 1e-5, &format!("{method} {name}"));
            }
        }
    }
}

#[test]
fn training_equals_reference_on_flex() {
    training_equals_reference(Backend::Flex);
}

#[test]
fn training_equals_reference_on_ndarray() {
    training_equals_reference(Backend::Ndarray);
}

/// The first iteration on `backend` from seed 0: every network's loss, and every weight after
/// the step (a monotone function of the gradient under RMSProp's first step).
fn first_iteration(backend: Backend) -> (Vec<f32>, Vec<f32>) {
    let config = TrainConfig {
        map: super::common::repo("configs/maps/map1.toml"),
        method: Method::Z,
        rollouts: 4,
        iterations: 1,
        backend,
        ..TrainConfig::default()
    };
    let mut run = Run::new(config).unwrap();
    let log = run.step().unwrap();
    let losses = log
        .losses
        .policy
        .iter()
        .chain(&log.losses.value)
        .chain(&log.losses.z)
        .copied()
        .collect();
    (losses, super::common::weights(&run))
}

/// Losses agree to 1e-4 relative; updated weights to 1e-5 absolute (a step is about lr = 0.005
/// times a unit-scale ratio, so this checks the gradients to about 0.2%).
fn assert_same_first_iteration(a: Backend, b: Backend) {
    let ((la, wa), (lb, wb)) = (first_iteration(a), first_iteration(b));
    for (x, y) in la.iter().zip(&lb) {
        assert!(close(*x, *y, 1e-4), "{a} vs {b}: loss {x} vs {y}");
    }
    let diff = wa.iter().zip(&wb).fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
    assert!(diff < 1e-5, "{a} vs {b}: weights after one step differ by {diff}");
}

#[test]
fn flex_and_ndarray_agree_on_the_first_iteration() {
    assert_same_first_iteration(Backend::Flex, Backend::Ndarray);
}

/// Runs with `--features wgpu` (e.g. on lavapipe) or `--features cuda`; `SEF_GPU_BACKEND=cuda`
/// picks CUDA when both are compiled in.
#[cfg(any(feature = "wgpu", feature = "cuda"))]
#[test]
fn gpu_backend_agrees_with_flex_on_the_first_iteration() {
    let gpu = match std::env::var("SEF_GPU_BACKEND").as_deref() {
        Ok("cuda") => Backend::Cuda,
        _ if cfg!(feature = "wgpu") => Backend::Wgpu,
        _ => Backend::Cuda,
    };
    assert_same_first_iteration(Backend::Flex, gpu);
}

fn read<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

fn grad_of<const D: usize>(param: &Tensor<D>, grads: &burn::tensor::Gradients) -> Vec<f32> {
    read(param.grad(grads).expect("the parameter has a gradient"))
}

/// Random one-hot rows over `d_input` inputs, `per_row` hot slots each (the second slot in
/// the upper half, as [state ‖ task]), with row 1 repeated at row 4.
fn random_rows(rng: &mut impl Rng, n_rows: usize, d_input: usize, per_row: usize) -> OneHotRows {
    let mut active = Vec::new();
    for r in 0..n_rows {
        let row: Vec<usize> = (0..per_row)
            .map(|slot| {
                let half = d_input / per_row;
                slot * half + rng.random_range(0..half)
            })
            .collect();
        if r == 4 {
            let repeat = active[per_row..2 * per_row].to_vec();
            active.extend(repeat);
        } else {
            active.extend(row);
        }
    }
    OneHotRows { active, per_row }
}

/// Weights `[rows, width]` of the outputs in a test loss Σ w·y: random, with whole rows zero
/// (rows the backward must skip) and, at `all_zero`, every row zero.
fn output_weights(rng: &mut impl Rng, n_rows: usize, width: usize, all_zero: bool) -> Vec<f32> {
    (0..n_rows * width)
        .map(|i| {
            if all_zero || (i / width) % 3 == 2 {
                0.0
            } else {
                rng.random_range(-1.0..1.0)
            }
        })
        .collect()
}

/// The MLP op against the stock lookup chain and the dense reference under autodiff: the
/// outputs, and every weight's and bias's gradient of a loss Σ w·y, on random shapes: one to
/// three hidden layers, one and two hot slots, repeated rows, rows with a zero gradient and
/// an all-zero gradient; the gradients come from `backward()` on the op's node.
fn mlp_op_equals_stock(device: Device) {
    assert!(ops::has_kernels(&device, DType::F32), "the ops run sef's kernels here");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let shapes = [
        (vec![7], 1),
        (vec![16, 16], 1),
        (vec![16, 16], 2),
        (vec![5, 9, 6], 2),
        (vec![33], 2),
    ];
    for (case, (hidden, per_row)) in shapes.into_iter().enumerate() {
        let d_input = rng.random_range(8..40) * per_row;
        let d_output = rng.random_range(1..9);
        let n_rows = rng.random_range(6..50);
        let net = MlpConfig {
            d_input,
            hidden: hidden.clone(),
            d_output,
        }
        .init(&device, &mut rng);
        let rows = Arc::new(random_rows(&mut rng, n_rows, d_input, per_row));
        let w = output_weights(&mut rng, n_rows, d_output, case == 4);
        let what = format!("hidden {hidden:?}, {per_row} hot, {n_rows} rows, {d_output} outputs");
        let loss_grads = |out: Tensor<2>| {
            let weights = Tensor::<2>::from_data(TensorData::new(w.clone(), [n_rows, d_output]), &device);
            (out * weights).sum().backward()
        };
        let op_out = net.forward(&rows);
        let op_grads = loss_grads(op_out.clone());
        for (name, reference) in [
            ("stock", stock::one_hot_mlp(&net.layers, &rows)),
            ("dense", net.forward_reference(&rows)),
        ] {
            assert_same_gradient(
                &read(op_out.clone()),
                &read(reference.clone()),
                1e-6,
                &format!("{what}: {name} forward"),
            );
            let grads = loss_grads(reference);
            for (l, layer) in net.layers.iter().enumerate() {
                let bias = layer.bias.as_ref().unwrap().val();
                for (param, got, want) in [
                    (
                        "weight",
                        grad_of(&layer.weight.val(), &op_grads),
                        grad_of(&layer.weight.val(), &grads),
                    ),
                    ("bias", grad_of(&bias, &op_grads), grad_of(&bias, &grads)),
                ] {
                    assert_same_gradient(&got, &want, 1e-5, &format!("{what}: layer {l} {param} vs {name}"));
                }
            }
        }
        // Untracked (inference) on the inner backend: the same outputs.
        let valid: Mlp = burn::module::Module::valid(&net);
        let inner = valid.forward(&rows);
        assert_same_gradient(&read(inner), &read(op_out), 0.0, &format!("{what}: untracked forward"));
    }
}

#[test]
fn mlp_op_equals_stock_on_flex() {
    mlp_op_equals_stock(Device::flex().autodiff());
}

#[test]
#[allow(deprecated)]
fn mlp_op_equals_stock_on_ndarray() {
    mlp_op_equals_stock(Device::ndarray().autodiff());
}

/// The loss ops against their stock forms under autodiff: value and gradient with respect to
/// the network outputs, on random per-row targets with rows that carry no sample, scaled by
/// an upstream gradient (the loss times 3 before `backward()`).
fn loss_ops_equal_stock(device: Device) {
    assert!(ops::has_kernels(&device, DType::F32), "the ops run sef's kernels here");
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    type LossPair = (
        fn(Tensor<2>, Tensor<2>, usize) -> Tensor<1>,
        fn(Tensor<2>, Tensor<2>, usize) -> Tensor<1>,
    );
    let cases: [(&str, LossPair, usize, usize); 3] = [
        (
            "weighted nll, 8 classes",
            (ops::weighted_nll, stock::weighted_nll),
            8,
            8,
        ),
        (
            "weighted nll, 2 classes",
            (ops::weighted_nll, stock::weighted_nll),
            2,
            2,
        ),
        ("squared error", (ops::squared_error, stock::squared_error), 1, 3),
    ];
    for (name, (op, reference), width, target_width) in cases {
        let n_rows = rng.random_range(5..60);
        let samples = rng.random_range(1..500);
        let logits: Vec<f32> = (0..n_rows * width).map(|_| rng.random_range(-3.0..3.0)).collect();
        let targets: Vec<f32> = (0..n_rows * target_width)
            .map(|i| {
                if (i / target_width) % 4 == 1 {
                    0.0
                } else {
                    rng.random_range(-2.0..2.0)
                }
            })
            .collect();
        let run = |f: fn(Tensor<2>, Tensor<2>, usize) -> Tensor<1>| {
            let z = Tensor::<2>::from_data(TensorData::new(logits.clone(), [n_rows, width]), &device).require_grad();
            let t = Tensor::<2>::from_data(TensorData::new(targets.clone(), [n_rows, target_width]), &device);
            let loss = f(z.clone(), t, samples);
            let value: f32 = loss.clone().into_scalar();
            let grads = loss.mul_scalar(3.0).backward();
            (value, grad_of(&z, &grads))
        };
        let ((v_op, g_op), (v_ref, g_ref)) = (run(op), run(reference));
        assert!(close(v_op, v_ref, 1e-5), "{name}: loss {v_op} vs {v_ref}");
        assert_same_gradient(&g_op, &g_ref, 1e-5, name);
    }
}

#[test]
fn loss_ops_equal_stock_on_flex() {
    loss_ops_equal_stock(Device::flex().autodiff());
}

#[test]
#[allow(deprecated)]
fn loss_ops_equal_stock_on_ndarray() {
    loss_ops_equal_stock(Device::ndarray().autodiff());
}
