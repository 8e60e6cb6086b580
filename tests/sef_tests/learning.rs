//! Learning and reproducibility of whole runs.

use super::common::{repo, weights};
use sef::losses::Layout;
use sef::{Method, Run, TrainConfig};

fn config(method: Method, iterations: usize, seed: u64) -> TrainConfig {
    TrainConfig {
        map: repo("configs/maps/map1.toml"),
        method,
        rollouts: 8,
        iterations,
        seed,
        ..TrainConfig::default()
    }
}

/// Mean redundant steps over tasks per iteration.
fn curve(run: &mut Run) -> Vec<f32> {
    let mut out = Vec::new();
    while !run.done() {
        let log = run.step().unwrap();
        out.push(log.tasks.iter().map(|t| t.stats.redundant_steps).sum::<f32>() / log.tasks.len() as f32);
    }
    out
}

/// The curves of whole runs, trained side by side on their own threads, in `configs` order,
/// with their losses' targets laid out by `layout`.
fn curves_side_by_side(configs: Vec<TrainConfig>, layout: Layout) -> Vec<Vec<f32>> {
    std::thread::scope(|s| {
        let handles: Vec<_> = configs
            .into_iter()
            .map(|cfg| {
                s.spawn(move || {
                    let mut run = Run::new(cfg).unwrap();
                    run.layout = layout;
                    curve(&mut run)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    })
}

fn mean(xs: &[f32]) -> f32 {
    xs.iter().sum::<f32>() / xs.len() as f32
}

#[test]
fn every_method_learns_the_gated_map() {
    // 400 iterations of E = 8 (about 5 s a method in release mode), the methods side by side.
    // Measured over seeds 1-2: the last 50 iterations average 2-31 redundant steps against
    // 48.5-49 for the near-uniform initial policies.
    let iterations = 400;
    let curves = curves_side_by_side(Method::ALL.map(|m| config(m, iterations, 1)).to_vec(), Layout::PerRow);
    for (method, c) in Method::ALL.into_iter().zip(curves) {
        let (first, last) = (mean(&c[..10]), mean(&c[iterations - 50..]));
        assert!(
            first > 45.0,
            "{method}: the initial policy is near-uniform, far from optimal; got {first}"
        );
        assert!(last < 0.75 * first, "{method}: redundant steps {first:.1} -> {last:.1}");
    }
}

#[test]
fn same_seed_same_curves() {
    for method in [Method::Z, Method::Compound] {
        let csv = |seed| {
            let mut run = Run::new(config(method, 4, seed)).unwrap();
            curve(&mut run);
            run.curves_csv()
        };
        let a = csv(3);
        assert_eq!(a, csv(3), "{method}");
        assert_ne!(a, csv(4), "{method}");
        assert_eq!(a.lines().count(), 1 + 4 * 2);
    }
}

#[test]
fn a_checkpoint_resumes_exactly() {
    for method in [Method::Z, Method::Oracle, Method::Compound] {
        let dir = tempfile::tempdir().unwrap();
        let mut straight = Run::new(config(method, 8, 5)).unwrap();
        curve(&mut straight);
        let mut first = Run::new(config(method, 8, 5)).unwrap();
        for _ in 0..3 {
            first.step().unwrap();
        }
        first.save(dir.path()).unwrap();
        drop(first);
        let mut resumed = sef::train::checkpoint::load(dir.path()).unwrap();
        assert_eq!(resumed.iteration, 3);
        curve(&mut resumed);
        assert_eq!(resumed.curves_csv(), straight.curves_csv(), "{method}");
        assert_eq!(resumed.zmaps_csv(), straight.zmaps_csv(), "{method}");
        assert_eq!(weights(&resumed), weights(&straight), "{method}");
    }
}

#[test]
fn training_and_the_reference_learn_alike() {
    // The same runs trained as usual and by the per-sample reference: map 1, `z` (the method
    // with the most networks), 200 iterations of E = 8, seeds 1-2. Rounding differs between
    // the two, so the sampled actions part ways and the curves are compared in distribution:
    // both learn (measured in training: 48.8 redundant steps over the first 10 iterations,
    // 43.6-44.0 over the last 50), and the means of their last 50 iterations agree within
    // the spread between seeds plus one.
    let iterations = 200;
    let configs = vec![config(Method::Z, iterations, 1), config(Method::Z, iterations, 2)];
    let (training, reference) = std::thread::scope(|s| {
        let reference = s.spawn(|| curves_side_by_side(configs.clone(), Layout::PerSample));
        (
            curves_side_by_side(configs.clone(), Layout::PerRow),
            reference.join().unwrap(),
        )
    });
    let last = |c: &[f32]| mean(&c[iterations - 50..]);
    for (name, c) in [("training", &training), ("reference", &reference)]
        .iter()
        .flat_map(|(n, cs)| cs.iter().map(move |c| (n, c)))
    {
        assert!(
            last(c) < mean(&c[..10]) - 2.0,
            "{name}: {:.1} -> {:.1}",
            mean(&c[..10]),
            last(c)
        );
    }
    let finals = |cs: &[Vec<f32>]| -> Vec<f32> { cs.iter().map(|c| last(c)).collect() };
    let (t, r) = (finals(&training), finals(&reference));
    let spread = (t[0] - t[1]).abs().max((r[0] - r[1]).abs());
    assert!(
        (mean(&t) - mean(&r)).abs() <= spread + 1.0,
        "last 50 iterations: training {t:?} vs reference {r:?}"
    );
}

#[test]
fn the_episode_rules_are_the_configs() {
    // Three actions an episode, -2 a step, +5 at the goal: no episode is longer, and a task
    // that never reached its goal returned exactly 3 × -2.
    let mut run = Run::new(TrainConfig {
        max_steps: 3,
        step_reward: -2.0,
        goal_reward: 5.0,
        ..config(Method::Independent, 2, 1)
    })
    .unwrap();
    let mut failed = 0;
    for _ in 0..2 {
        let log = run.step().unwrap();
        for t in &log.tasks {
            assert!(t.stats.steps <= 3 * 8, "{:?}", t.stats);
            assert!((-6.0..=5.0).contains(&t.stats.mean_return), "{:?}", t.stats);
            if t.stats.success_rate == 0.0 {
                assert!((t.stats.mean_return + 6.0).abs() < 1e-5, "{:?}", t.stats);
                failed += 1;
            }
        }
    }
    assert!(failed > 0, "some task never reached its goal in 3 actions");
}

#[test]
fn any_number_of_threads_gives_the_same_run_bit_for_bit() {
    // A run's networks go side by side on its threads; each network's arithmetic is the same
    // on any number of them, so the curves, Z maps and weights are identical. Map 2 `z` (14
    // networks), 30 iterations, on pools of 1, 2 and 3 threads.
    let run_on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut run = Run::new(TrainConfig {
                map: repo("configs/maps/map2.toml"),
                method: Method::Z,
                rollouts: 4,
                iterations: 30,
                zmap_every: 10,
                seed: 3,
                ..TrainConfig::default()
            })
            .unwrap();
            while !run.done() {
                run.step().unwrap();
            }
            (run.curves_csv(), run.zmaps_csv(), weights(&run))
        })
    };
    let one = run_on(1);
    assert!(one.1.lines().count() > 1000, "Z maps recorded");
    for threads in [2, 3] {
        let other = run_on(threads);
        assert_eq!(one.0, other.0, "curves on {threads} threads");
        assert_eq!(one.1, other.1, "Z maps on {threads} threads");
        assert!(one.2 == other.2, "weights on {threads} threads");
    }
}
