//! Experiments, reports, evaluation: statistics on synthetic data, grids and shards,
//! resumption, report files, eval reproducibility.

use super::common::repo;
use sef::evaluate::{EvalStarts, evaluate};
use sef::experiment::{self, ExperimentConfig, Shard};
use sef::report::stats::{bootstrap, iqm, mean, moving_average};
use sef::{Backend, Method};

#[test]
fn bootstrap_and_iqm_on_known_data() {
    // A constant sample has a degenerate interval at its value.
    let e = bootstrap(&[2.5; 6], 1);
    assert_eq!((e.mean, e.lo, e.hi), (2.5, 2.5, 2.5));
    // Normal-ish data: the 95% interval of the mean is close to mean ± 1.96 σ/√n.
    let xs: Vec<f64> = (0..400).map(|i| ((i * 7919) % 400) as f64 / 399.0).collect(); // uniform on [0, 1]
    let e = bootstrap(&xs, 2);
    let half = 1.96 * (1.0f64 / 12.0).sqrt() / 20.0;
    assert!((e.mean - 0.5).abs() < 1e-9);
    assert!(((e.hi - e.lo) / 2.0 - half).abs() < 0.2 * half, "{e:?} vs ±{half}");
    assert!(e.lo < 0.5 && e.hi > 0.5);
    // Reproducible for a seed.
    assert_eq!(bootstrap(&xs, 2), e);
    // IQM: the mean of the middle half.
    assert_eq!(iqm(&[8.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]), 4.5);
    assert_eq!(iqm(&[1.0, 1.0, 1.0, 100.0]), 1.0);
    // With fractional cuts (n = 6: drop 1.5 points each end).
    assert!((iqm(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]) - 3.5).abs() < 1e-12);
    // The paper's moving average: a window of ±5 around each point.
    let y: Vec<f64> = (0..20).map(|i| i as f64).collect();
    let s = moving_average(&y);
    assert_eq!(s[10], mean(&y[5..15]));
    assert_eq!(s[0], mean(&y[0..5]));
}

fn tiny() -> ExperimentConfig {
    let text = r#"
name = "tiny"
map = "maps/map1.toml"
methods = ["independent", "z"]
rollouts = [2, 3]
seeds = [1, 2]
iterations = 6
[train]
hidden = [16]
checkpoint_every = 2
zmap_every = 2
"#;
    ExperimentConfig::parse(text, "tiny.toml", &repo("configs")).unwrap()
}

#[test]
fn shards_partition_the_grid() {
    let cfg = tiny();
    let all = cfg.cells();
    assert_eq!(all.len(), 2 * 2 * 2);
    for n in 1..=5 {
        let mut union: Vec<String> = (0..n)
            .flat_map(|i| Shard { index: i, count: n }.select(cfg.cells()))
            .map(|c| c.name())
            .collect();
        let total = union.len();
        union.sort();
        union.dedup();
        assert_eq!((total, union.len()), (all.len(), all.len()), "{n} shards");
    }
    assert!("3/2".parse::<Shard>().is_err() && "1/0".parse::<Shard>().is_err() && "x".parse::<Shard>().is_err());
    assert_eq!("1/4".parse::<Shard>().unwrap(), Shard { index: 1, count: 4 });
}

#[test]
fn experiment_runs_resumes_and_reports() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exp");
    let cfg = tiny();
    // Shard 0 of 2 first: only its cells run.
    let ran = experiment::run(&cfg, &out, 2, Shard { index: 0, count: 2 }, false).unwrap();
    assert_eq!(ran.len(), 4);
    // Then the whole grid: the shard's cells are complete and are not run again.
    let ran_all = experiment::run(&cfg, &out, 2, Shard::ALL, false).unwrap();
    assert_eq!(ran_all.len(), 4);
    assert!(ran.iter().all(|c| !ran_all.contains(c)));
    // An interrupted cell (checkpoint at iteration 4 of 6) is resumed to the same result.
    let cell = out.join("z-e3-s2");
    let complete = std::fs::read_to_string(cell.join("curves.csv")).unwrap();
    let mut partial = sef::Run::new(cfg.train_config(&cfg.cells()[7], "tiny").unwrap()).unwrap();
    assert_eq!(cfg.cells()[7].name(), "z-e3-s2");
    for _ in 0..4 {
        partial.step().unwrap();
    }
    std::fs::remove_dir_all(&cell).unwrap();
    std::fs::create_dir_all(&cell).unwrap();
    partial.save(&cell).unwrap();
    std::fs::write(cell.join("config.toml"), partial.config.to_toml()).unwrap();
    // Mark the checkpoint's first curve row: a resumed run keeps it, a restarted one would not.
    let saved = cell.join("checkpoint/curves.csv");
    let text = std::fs::read_to_string(&saved).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut fields: Vec<String> = lines[1].split(',').map(String::from).collect();
    fields[3] = "999".into();
    lines[1] = fields.join(",");
    let marked = lines.join("\n") + "\n";
    std::fs::write(&saved, &marked).unwrap();
    // The checkpoint's stamp of its curves must follow the edit, or the resume refuses them.
    let meta_path = cell.join("checkpoint/meta.json");
    let mut meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&meta_path).unwrap()).unwrap();
    meta["files"]["curves.csv"] = serde_json::json!({
        "bytes": marked.len(),
        "fingerprint": sef::files::fingerprint(marked.as_bytes()),
    });
    std::fs::write(&meta_path, meta.to_string()).unwrap();
    let again = experiment::run(&cfg, &out, 1, Shard::ALL, false).unwrap();
    assert_eq!(again, vec!["z-e3-s2".to_string()]);
    let resumed = std::fs::read_to_string(cell.join("curves.csv")).unwrap();
    assert!(resumed.lines().nth(1).unwrap().contains(",999,"), "{resumed}");
    let unmark = |t: &str| t.lines().skip(2).collect::<Vec<_>>().join("\n");
    assert_eq!(unmark(&resumed), unmark(&complete));
    // The report has every figure and table.
    let files = experiment::report(std::slice::from_ref(&out), &out).unwrap();
    for f in [
        "summary.csv",
        "summary.md",
        "curves.png",
        "zmap_0_1.png",
        "z_agreement.png",
        "report.md",
    ] {
        assert!(files.contains(&f.to_string()) && out.join(f).is_file(), "{f}");
    }
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(summary.lines().count(), 1 + 4, "{summary}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("![learning curves](curves.png)") && md.contains("name = \"tiny\""),
        "{md}"
    );
}

#[test]
fn eval_reproduces_for_a_seed_and_across_cpu_backends() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = sef::TrainConfig {
        map: repo("configs/maps/map1.toml"),
        method: Method::Oracle,
        rollouts: 4,
        iterations: 30,
        hidden: vec![32],
        ..Default::default()
    };
    let mut run = sef::Run::new(cfg).unwrap();
    run.train(dir.path(), &mut |_, _| {}).unwrap();
    let mut flex = sef::train::checkpoint::load(dir.path()).unwrap();
    let a = evaluate(&mut flex, EvalStarts::Random(50), false, 9).unwrap();
    assert_eq!(a, evaluate(&mut flex, EvalStarts::Random(50), false, 9).unwrap());
    assert_ne!(a, evaluate(&mut flex, EvalStarts::Random(50), false, 10).unwrap());
    // The reloaded networks are the trained ones.
    assert_eq!(
        evaluate(&mut run, EvalStarts::EveryCell, true, 0).unwrap(),
        evaluate(&mut flex, EvalStarts::EveryCell, true, 0).unwrap()
    );
    // The same numbers on ndarray, greedy and sampled.
    let mut nd = sef::train::checkpoint::load_with(dir.path(), Some(Backend::Ndarray)).unwrap();
    assert_eq!(
        evaluate(&mut nd, EvalStarts::EveryCell, true, 0).unwrap(),
        evaluate(&mut flex, EvalStarts::EveryCell, true, 0).unwrap()
    );
    assert_eq!(evaluate(&mut nd, EvalStarts::Random(50), false, 9).unwrap(), a);
}

#[test]
fn shipped_models_reach_every_goal_greedily() {
    let mut n = 0;
    for entry in std::fs::read_dir(repo("models")).unwrap() {
        let dir = entry.unwrap().path();
        if !dir.is_dir() {
            continue;
        }
        let mut run = sef::train::checkpoint::load(&dir).unwrap();
        assert!(!run.resumable, "{}: models ship without optimizer state", dir.display());
        for e in evaluate(&mut run, EvalStarts::EveryCell, true, 0).unwrap() {
            assert!(
                e.stats.success_rate >= 0.95,
                "{} task {}: greedy success {}",
                dir.display(),
                e.task,
                e.stats.success_rate
            );
        }
        n += 1;
    }
    assert_eq!(n, 3, "one model per paper environment");
}

#[test]
fn config_paths_are_normalised() {
    use sef::files::normalize;
    use std::path::Path;
    assert_eq!(
        normalize(Path::new("configs/paper/../maps/map1.toml")),
        Path::new("configs/maps/map1.toml")
    );
    assert_eq!(normalize(Path::new("./a/./b/../c")), Path::new("a/c"));
    // A leading `..` has nothing to fold into, and stays.
    assert_eq!(normalize(Path::new("../x/y/../z")), Path::new("../x/z"));
    // Below the working directory: relative to it.
    let cwd = std::env::current_dir().unwrap();
    assert_eq!(normalize(&cwd.join("configs/paper/../maps")), Path::new("configs/maps"));
}
