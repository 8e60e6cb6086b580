//! Experiments, reports, evaluation: statistics on synthetic data, grids and shards,
//! resumption, report files, eval reproducibility.

use super::common::repo;
use sef::evaluate::{EvalStarts, evaluate};
use sef::experiment::{self, ExperimentConfig, Shard};
use sef::report::stats::{bootstrap, iqm, mean, moving_average, prediction_interval};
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
    // One more draw's 95% interval: mean ± t(n - 1) · sd · √(1 + 1/n); t(2) = 4.303.
    let (lo, hi) = prediction_interval(&[1.0, 2.0, 3.0]).unwrap();
    let half = 4.303 * (4.0f64 / 3.0).sqrt();
    assert!((lo - (2.0 - half)).abs() < 1e-12 && (hi - (2.0 + half)).abs() < 1e-12);
    assert_eq!(prediction_interval(&[1.0]), None);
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
fn jobs_split_the_threads_and_never_outnumber_the_runs() {
    use sef::experiment::job_split;
    // The default on 2 cores: two jobs of one thread.
    assert_eq!(job_split(2, 2, 36), (2, 1));
    // A small shard on a big machine: each run gets more threads.
    assert_eq!(job_split(16, 16, 3), (3, 5));
    assert_eq!(job_split(16, 4, 36), (4, 4));
    // More jobs than threads still give every job one; nothing pending, one idle job.
    assert_eq!(job_split(2, 8, 36), (8, 1));
    assert_eq!(job_split(4, 4, 0), (1, 4));
}

#[test]
fn experiment_runs_resumes_and_reports() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exp");
    let cfg = tiny();
    // Shard 0 of 2 first: only its cells run.
    let ran = experiment::run(&cfg, &out, 2, Shard { index: 0, count: 2 }, false, &sef::Stop::new()).unwrap();
    assert_eq!(ran.done.len(), 4);
    // Then the whole grid: the shard's cells are complete and are not run again.
    let ran_all = experiment::run(&cfg, &out, 2, Shard::ALL, false, &sef::Stop::new()).unwrap();
    assert_eq!(ran_all.done.len(), 4);
    assert!(ran.done.iter().all(|c| !ran_all.done.contains(c)));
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
    // The checkpoint's stamp of its curves must follow the edit, or the resume refuses them,
    // and its record loses its own digest (as one written before it had one).
    let meta_path = cell.join("checkpoint/meta.json");
    let mut meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&meta_path).unwrap()).unwrap();
    meta.as_object_mut().unwrap().remove("digest").unwrap();
    meta["files"]["curves.csv"] = serde_json::json!({
        "bytes": marked.len(),
        "fingerprint": sef::files::fingerprint(marked.as_bytes()),
    });
    std::fs::write(&meta_path, meta.to_string()).unwrap();
    let again = experiment::run(&cfg, &out, 1, Shard::ALL, false, &sef::Stop::new()).unwrap();
    assert_eq!(again.done, vec!["z-e3-s2".to_string()]);
    let resumed = std::fs::read_to_string(cell.join("curves.csv")).unwrap();
    assert!(resumed.lines().nth(1).unwrap().contains(",999,"), "{resumed}");
    let unmark = |t: &str| t.lines().skip(2).collect::<Vec<_>>().join("\n");
    assert_eq!(unmark(&resumed), unmark(&complete));
    // The report has every figure and table.
    let files = experiment::report(std::slice::from_ref(&out), &out, &sef::Stop::new())
        .unwrap()
        .files;
    for f in [
        "summary.csv",
        "summary.md",
        "curves.png",
        "zmap_0_1.png",
        "z_agreement.png",
        "z_agreement.csv",
        "report.md",
    ] {
        assert!(files.contains(&f.to_string()) && out.join(f).is_file(), "{f}");
    }
    // Z against the oracle: per E and recorded iteration (1, 2, 4, 6) of pair (0, 1), both
    // seeds, precision and recall in [0, 1] where defined.
    let agreement = std::fs::read_to_string(out.join("z_agreement.csv")).unwrap();
    let rows: Vec<Vec<&str>> = agreement.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2 * 4, "{agreement}");
    for r in &rows {
        assert_eq!((r[0], r[1], r[4]), ("0", "1", "2"), "{agreement}");
        for v in [r[5], r[8], r[11]].into_iter().filter(|v| !v.is_empty()) {
            assert!((0.0..=1.0).contains(&v.parse::<f64>().unwrap()), "{agreement}");
        }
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
    run.train(dir.path(), &sef::Stop::new(), &mut |_, _| {}).unwrap();
    let mut flex = sef::train::checkpoint::load(dir.path()).unwrap();
    let a = evaluate(&mut flex, EvalStarts::Random(50), false, 9, &sef::Stop::new()).unwrap();
    assert_eq!(
        a,
        evaluate(&mut flex, EvalStarts::Random(50), false, 9, &sef::Stop::new()).unwrap()
    );
    assert_ne!(
        a,
        evaluate(&mut flex, EvalStarts::Random(50), false, 10, &sef::Stop::new()).unwrap()
    );
    // The reloaded networks are the trained ones.
    assert_eq!(
        evaluate(&mut run, EvalStarts::EveryCell, true, 0, &sef::Stop::new()).unwrap(),
        evaluate(&mut flex, EvalStarts::EveryCell, true, 0, &sef::Stop::new()).unwrap()
    );
    // The same numbers on ndarray, greedy and sampled.
    let mut nd = sef::train::checkpoint::load_with(dir.path(), Some(Backend::Ndarray)).unwrap();
    assert_eq!(
        evaluate(&mut nd, EvalStarts::EveryCell, true, 0, &sef::Stop::new()).unwrap(),
        evaluate(&mut flex, EvalStarts::EveryCell, true, 0, &sef::Stop::new()).unwrap()
    );
    assert_eq!(
        evaluate(&mut nd, EvalStarts::Random(50), false, 9, &sef::Stop::new()).unwrap(),
        a
    );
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
        for e in evaluate(&mut run, EvalStarts::EveryCell, true, 0, &sef::Stop::new()).unwrap() {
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

fn with_variants(extra: &str) -> sef::Result<ExperimentConfig> {
    let text = format!(
        r#"
name = "ablation"
map = "maps/map1.toml"
methods = ["oracle", "z"]
rollouts = [2]
seeds = [1, 2]
iterations = 4
[train]
hidden = [16]
checkpoint_every = 2
zmap_every = 2
{extra}
"#
    );
    ExperimentConfig::parse(&text, "ablation.toml", &repo("configs"))
}

const TWO_VARIANTS: &str = "[variants.zc01]\nz_c = 0.1\n[variants.head]\nvariant = \"head\"\n";

#[test]
fn variants_name_their_runs_and_override_after_train() {
    let cfg = with_variants(TWO_VARIANTS).unwrap();
    let names: Vec<String> = cfg.cells().iter().map(|c| c.name()).collect();
    // Rollouts, then variant (by name), then method, then seed.
    assert_eq!(
        names,
        [
            "oracle-head-e2-s1",
            "oracle-head-e2-s2",
            "z-head-e2-s1",
            "z-head-e2-s2",
            "oracle-zc01-e2-s1",
            "oracle-zc01-e2-s2",
            "z-zc01-e2-s1",
            "z-zc01-e2-s2"
        ]
    );
    let cells = cfg.cells();
    let zc01 = cfg.train_config(&cells[6], "ablation").unwrap();
    let head = cfg.train_config(&cells[2], "ablation").unwrap();
    let default = sef::TrainConfig::default();
    assert_eq!(
        (zc01.z_c, zc01.variant, zc01.hidden.clone()),
        (0.1, default.variant, vec![16])
    );
    assert_eq!((head.z_c, head.variant), (default.z_c, sef::sharing::Variant::Head));
    // The report reads the variant back from the folder name and the run's config.
    for c in &cells {
        let v = sef::runs::variant_of(&c.name(), c.method, c.rollouts, c.seed);
        assert_eq!(v, c.variant, "{}", c.name());
    }
    assert_eq!(sef::runs::variant_of("z-e2-s1", Method::Z, 2, 1), None);
    // Without variants the names are as before.
    assert_eq!(tiny().cells()[0].name(), "independent-e2-s1");
}

#[test]
fn bad_variants_are_refused_with_the_section_and_the_nearest_key() {
    let err = |extra: &str| with_variants(extra).unwrap_err().to_string();
    let e = err("[variants.zc01]\nz_cc = 0.1\n");
    assert!(e.contains("[variants.zc01]") && e.contains("did you mean `z_c`"), "{e}");
    let e = err("[variants.long]\niterations = 9\n");
    assert!(
        e.contains("[variants.long].iterations") && e.contains("set by the experiment's grid"),
        "{e}"
    );
    let e = err("[variants.big]\nz_c = 7.0\n");
    assert!(e.contains("z_c"), "{e}");
    let e = err("[variants.\"a/b\"]\nz_c = 0.1\n");
    assert!(e.contains("variants.a/b") && e.contains("variant name"), "{e}");
    let e = err("[variants.x]\nstarts = \"table\"\nmap = \"m\"\n");
    assert!(e.contains("[variants.x].map"), "{e}");
}

#[test]
fn variant_experiments_resume_and_merge_shards_into_one_report() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = with_variants(TWO_VARIANTS).unwrap();
    let (a, b) = (dir.path().join("shard0"), dir.path().join("shard1"));
    assert_eq!(
        experiment::run(&cfg, &a, 2, Shard { index: 0, count: 2 }, false, &sef::Stop::new())
            .unwrap()
            .done
            .len(),
        4
    );
    // Shard 1 stops half way: one run is left at its checkpoint, and the next call resumes
    // it to the run it would have been.
    assert_eq!(
        experiment::run(&cfg, &b, 2, Shard { index: 1, count: 2 }, false, &sef::Stop::new())
            .unwrap()
            .done
            .len(),
        4
    );
    let cell = b.join("z-zc01-e2-s2");
    let complete = std::fs::read_to_string(cell.join("curves.csv")).unwrap();
    let mut partial = sef::Run::new(cfg.train_config(&cfg.cells()[7], "ablation").unwrap()).unwrap();
    partial.step().unwrap();
    partial.step().unwrap();
    std::fs::remove_dir_all(&cell).unwrap();
    std::fs::create_dir_all(&cell).unwrap();
    partial.save(&cell).unwrap();
    std::fs::write(cell.join("config.toml"), partial.config.to_toml()).unwrap();
    let again = experiment::run(&cfg, &b, 1, Shard { index: 1, count: 2 }, false, &sef::Stop::new()).unwrap();
    assert_eq!(again.done, vec!["z-zc01-e2-s2".to_string()]);
    assert_eq!(std::fs::read_to_string(cell.join("curves.csv")).unwrap(), complete);
    // The shards' report: one row per method × variant, both seeds in each.
    let out = dir.path().join("report");
    let files = experiment::report(&[a, b], &out, &sef::Stop::new()).unwrap().files;
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let rows: Vec<Vec<&str>> = summary.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let keys: Vec<(&str, &str, &str)> = rows.iter().map(|r| (r[0], r[1], r[3])).collect();
    assert_eq!(
        keys,
        [
            ("oracle", "head", "2"),
            ("oracle", "zc01", "2"),
            ("z", "head", "2"),
            ("z", "zc01", "2")
        ],
        "{summary}"
    );
    assert!(summary.starts_with("method,variant,rollouts,seeds,"), "{summary}");
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        md.contains("| method | variant | E |") && md.contains("| z | zc01 | 2 | 2 |"),
        "{md}"
    );
    // Four curves fit one figure; Z maps and agreement per variant.
    for f in [
        "curves.png",
        "zmap_0_1_head.png",
        "zmap_0_1_zc01.png",
        "z_agreement_zc01.png",
    ] {
        assert!(
            files.contains(&f.to_string()) && out.join(f).is_file(),
            "{f}: {files:?}"
        );
    }
    // Each run trained with its variant's overrides.
    let run_config =
        |name: &str| sef::TrainConfig::load(&dir.path().join("shard0").join(name).join("config.toml")).unwrap();
    assert_eq!(run_config("z-zc01-e2-s1").z_c, 0.1);
    assert_eq!(run_config("z-head-e2-s1").variant, sef::sharing::Variant::Head);
}

#[test]
fn many_variants_get_one_curves_figure_each() {
    let dir = tempfile::tempdir().unwrap();
    let variants: String = (1..=5).map(|i| format!("[variants.zc{i}]\nz_c = 0.{i}\n")).collect();
    let cfg = with_variants(&variants).unwrap();
    let cfg = ExperimentConfig {
        seeds: vec![1],
        iterations: 2,
        ..cfg
    };
    experiment::run(&cfg, dir.path(), 2, Shard::ALL, false, &sef::Stop::new()).unwrap();
    // 2 methods × 5 variants = 10 curves, more than the palette tells apart.
    let files = experiment::report(&[dir.path().to_path_buf()], dir.path(), &sef::Stop::new())
        .unwrap()
        .files;
    assert!(!files.contains(&"curves.png".to_string()), "{files:?}");
    for i in 1..=5 {
        let f = format!("curves_zc{i}.png");
        assert!(files.contains(&f) && dir.path().join(&f).is_file(), "{f}: {files:?}");
    }
}

#[test]
fn seed_lists_parse_ranges_and_refuse_repeats() {
    assert_eq!(experiment::parse_seeds("1-10").unwrap(), (1..=10).collect::<Vec<u64>>());
    assert_eq!(experiment::parse_seeds("1,2,5").unwrap(), vec![1, 2, 5]);
    assert_eq!(experiment::parse_seeds("1-3, 7").unwrap(), vec![1, 2, 3, 7]);
    for (bad, why) in [
        ("1-3,2", "each seed once"),
        ("5-1", "low to high"),
        ("x", "whole numbers"),
        ("", "whole numbers"),
        ("9223372036854775808", "at most"),
        ("0-20000", "at most 10000"),
    ] {
        let e = experiment::parse_seeds(bad).unwrap_err();
        assert!(e.contains(why), "{bad}: {e}");
    }
}

#[test]
fn profiles_apply_before_train_and_variants_and_refuse_grid_keys() {
    // The shipped authors' code profile, from an experiment file: every run gets its keys.
    let cfg = ExperimentConfig::load(&repo("configs/paper/env2-five-rooms-authors-code.toml")).unwrap();
    let train = cfg.train_config(&cfg.cells()[0], "env2").unwrap();
    assert_eq!(train.hidden, vec![256]);
    assert_eq!(train.variant, sef::sharing::Variant::Head);
    assert_eq!(train.starts, sef::config::Starts::Table);
    // The same profile as `sef train --config` gives the same config, flags aside.
    let direct = sef::TrainConfig::load(&repo("configs/profiles/authors-code.toml")).unwrap();
    assert_eq!(
        (direct.hidden, direct.variant, direct.starts),
        (train.hidden, train.variant, train.starts)
    );
    // Inside a variant: its profile, then its own keys, after [train].
    let text = r#"
name = "p"
map = "maps/map2.toml"
methods = ["z"]
rollouts = [8]
seeds = [1]
iterations = 2
[train]
z_c = 0.2
[variants.paper]
[variants.code]
profile = "profiles/authors-code.toml"
lr_z = 0.01
"#;
    let cfg = ExperimentConfig::parse(text, "p.toml", &repo("configs")).unwrap();
    let by_variant: Vec<(Option<String>, sef::TrainConfig)> = cfg
        .cells()
        .iter()
        .map(|c| (c.variant.clone(), cfg.train_config(c, "p").unwrap()))
        .collect();
    let code = &by_variant.iter().find(|(v, _)| v.as_deref() == Some("code")).unwrap().1;
    let paper = &by_variant
        .iter()
        .find(|(v, _)| v.as_deref() == Some("paper"))
        .unwrap()
        .1;
    assert_eq!((code.hidden.clone(), code.lr_z, code.z_c), (vec![256], 0.01, 0.3));
    assert_eq!((paper.hidden.clone(), paper.z_c), (vec![256, 256], 0.2));
    // A profile may not set what the grid sets.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("bad.toml"), "hidden = [8]\nseed = 3\n").unwrap();
    let text = format!(
        "name = \"b\"\nmap = {:?}\nprofile = \"bad.toml\"\nmethods = [\"z\"]\nrollouts = [2]\nseeds = [1]\niterations = 2\n",
        repo("configs/maps/map1.toml")
    );
    let err = ExperimentConfig::parse(&text, "b.toml", dir.path())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bad.toml.seed") && err.contains("set by the experiment's grid"),
        "{err}"
    );
}

#[test]
fn spearman_ranks_with_ties() {
    use sef::report::stats::spearman;
    assert!((spearman(&[1.0, 2.0, 3.0, 4.0], &[10.0, 20.0, 30.0, 40.0]) - 1.0).abs() < 1e-12);
    assert!((spearman(&[1.0, 2.0, 3.0, 4.0], &[4.0, 3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
    // Monotone but not linear is still 1; ties take their mean rank: x ranks 1, 2.5, 2.5, 4
    // against y ranks 1..4 gives 0.9486832980505138 (= 3 / sqrt(10)).
    assert!((spearman(&[1.0, 8.0, 27.0, 64.0], &[1.0, 2.0, 3.0, 4.0]) - 1.0).abs() < 1e-12);
    assert!((spearman(&[1.0, 2.0, 2.0, 3.0], &[1.0, 2.0, 3.0, 4.0]) - 3.0 / 10f64.sqrt()).abs() < 1e-12);
    assert!(spearman(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]).is_nan());
}

#[test]
fn z_maps_for_several_pairs_at_a_chosen_e_on_both_scales() {
    let dir = tempfile::tempdir().unwrap();
    let text = r#"
name = "zm"
map = "maps/map2.toml"
methods = ["z"]
rollouts = [2, 3]
seeds = [1, 2]
iterations = 4
[train]
hidden = [16]
zmap_every = 2
[report]
pair = [[0, 1], [1, 2]]
zmap_rollouts = 3
zmap_scale = "both"
"#;
    let cfg = ExperimentConfig::parse(text, "zm.toml", &repo("configs")).unwrap();
    assert_eq!(cfg.report.pair.0, vec![(0, 1), (1, 2)]);
    experiment::run(&cfg, dir.path(), 2, Shard::ALL, false, &sef::Stop::new()).unwrap();
    let files = experiment::report(&[dir.path().to_path_buf()], dir.path(), &sef::Stop::new())
        .unwrap()
        .files;
    for f in [
        "zmap_0_1.png",
        "zmap_0_1_auto.png",
        "zmap_1_2.png",
        "zmap_1_2_auto.png",
        "z_overlap.csv",
    ] {
        assert!(
            files.contains(&f.to_string()) && dir.path().join(f).is_file(),
            "{f}: {files:?}"
        );
    }
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(md.contains("`z-e3-s1`: E = 3, seed 1"), "{md}");
    // One row per pair (6 of 4 tasks), E and recorded iteration (1, 2, 4), both seeds.
    let overlap = std::fs::read_to_string(dir.path().join("z_overlap.csv")).unwrap();
    let rows: Vec<Vec<&str>> = overlap.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 6 * 2 * 3, "{overlap}");
    for r in &rows {
        let rho: f64 = r[5].parse().unwrap();
        assert!((-1.0..=1.0).contains(&rho) && r[4] == "2", "{overlap}");
    }
    // A single pair still reads and writes as `pair = [i, j]`.
    let one =
        ExperimentConfig::parse(&text.replace("[[0, 1], [1, 2]]", "[1, 3]"), "zm.toml", &repo("configs")).unwrap();
    assert_eq!(one.report.pair.0, vec![(1, 3)]);
    assert!(toml::to_string(&one).unwrap().contains("pair = [1, 3]"));
}

#[test]
fn reports_set_reference_runs_against_the_seeds_prediction_interval() {
    use sef::report::reference::Reference;
    let dir = tempfile::tempdir().unwrap();
    let (out, reference) = (dir.path().join("exp"), dir.path().join("reference.csv"));
    let text = format!(
        r#"
name = "ref"
map = "maps/map1.toml"
methods = ["independent", "oracle"]
rollouts = [2]
seeds = [1, 2, 3]
iterations = 20
[train]
hidden = [16]
[report]
reference = "{}"
reference_label = "the logs"
"#,
        reference.display()
    );
    // Before the file exists, the experiment is refused before anything trains.
    let err = ExperimentConfig::parse(&text, "ref.toml", &repo("configs")).unwrap_err();
    assert!(err.to_string().contains("reference.csv"), "{err}");
    // A placeholder that parses lets the grid run; the real reference is written after.
    std::fs::write(
        &reference,
        "method,rollouts,iteration,env_steps,return\noracle,2,1,10,0.5\n",
    )
    .unwrap();
    let cfg = ExperimentConfig::parse(&text, "ref.toml", &repo("configs")).unwrap();
    experiment::run(&cfg, &out, 2, Shard::ALL, false, &sef::Stop::new()).unwrap();
    // The reference: oracle = seed 1's own curve (inside its seeds' interval), independent =
    // seed 1's returns lowered by 2 and its steps halved (outside).
    let curves = sef::curves::Curves::parse(
        &std::fs::read_to_string(out.join("oracle-e2-s1/curves.csv")).unwrap(),
        "curves.csv",
    )
    .unwrap();
    // A byte-order mark and indented comments are read past.
    let mut csv = String::from("\u{feff}# a comment\n  # another\nmethod,rollouts,iteration,env_steps,return\n");
    for (method, shift, scale) in [("oracle", 0.0, 1.0), ("independent", -2.0, 0.5)] {
        for i in 0..20 {
            let ret = mean(&curves.returns.iter().map(|t| t[i]).collect::<Vec<_>>());
            csv += &format!("{method},2,{},{},{}\n", i + 1, curves.env_steps[i] * scale, ret + shift);
        }
    }
    std::fs::write(&reference, &csv).unwrap();
    let files = experiment::report(std::slice::from_ref(&out), &out, &sef::Stop::new())
        .unwrap()
        .files;
    assert!(
        files.contains(&"returns.png".to_string()) && out.join("returns.svg").is_file(),
        "{files:?}"
    );
    // Per method: mean return over iterations 9-10 and 19-20, env steps at 10 and 20.
    let table = std::fs::read_to_string(out.join("reference.csv")).unwrap();
    let rows: Vec<Vec<&str>> = table.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 8, "{table}");
    for r in &rows {
        let (lo, hi, value): (f64, f64, f64) = (r[9].parse().unwrap(), r[10].parse().unwrap(), r[11].parse().unwrap());
        let inside = if r[0] == "oracle" { "yes" } else { "no" };
        assert_eq!(
            (r[12], (lo..=hi).contains(&value)),
            (inside, inside == "yes"),
            "{table}"
        );
        assert!(lo < hi && r[6] == "3", "{table}");
    }
    let spans: Vec<(&str, &str, &str)> = rows.iter().take(4).map(|r| (r[3], r[4], r[5])).collect();
    assert_eq!(
        spans,
        [
            ("mean return", "9", "10"),
            ("env steps", "10", "10"),
            ("mean return", "19", "20"),
            ("env steps", "20", "20")
        ]
    );
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("## Against the logs") && md.contains("4 of 8 inside"),
        "{md}"
    );
    // A folder whose reference is gone still reports, without the comparison, and says why.
    std::fs::remove_file(&reference).unwrap();
    let report = experiment::report(std::slice::from_ref(&out), &out, &sef::Stop::new()).unwrap();
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("[report] reference") && w.contains("reference.csv")),
        "{:?}",
        report.warnings
    );
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(!md.contains("## Against") && md.contains("[report] reference"), "{md}");
    // The section's old files go with it: none stays behind looking current.
    for stale in ["reference.csv", "returns.png", "returns.svg"] {
        assert!(!out.join(stale).exists(), "{stale} stayed");
    }
    assert!(out.join("summary.csv").is_file() && out.join("curves.png").is_file());
    // A reference with no run of the grid, or a label without a reference, is refused at once.
    std::fs::write(
        &reference,
        "method,rollouts,iteration,env_steps,return\noracle,5,1,10,0.5\n",
    )
    .unwrap();
    let err = ExperimentConfig::parse(&text, "ref.toml", &repo("configs"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("report.reference") && err.contains("oracle at E = 5"),
        "{err}"
    );
    let unnamed = text.replace(&format!("reference = \"{}\"\n", reference.display()), "");
    let err = ExperimentConfig::parse(&unnamed, "ref.toml", &repo("configs"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("report.reference_label"), "{err}");
    // Bad references are refused with the line and what was expected.
    for (bad, says) in [
        (
            "method,rollouts,iteration,env_steps,return\nz,2,1,5,0\nz,2,2,4,0\n",
            "never decrease",
        ),
        (
            "method,rollouts,iteration,env_steps,return,return\nz,2,1,1,0,0\n",
            "twice",
        ),
        (
            "method,rollouts,iteration,env_steps,return\nz,2,1,1,0\nz,2,3,1,0\n",
            "line 3",
        ),
        (
            "method,rollouts,iteration,env_steps,return\nq,2,1,1,0\n",
            "expected a method",
        ),
        ("method,rollouts,iteration,return\nz,2,1,0\n", "no column env_steps"),
        ("method,rollouts,iteration,env_steps,return\nz,2,1,1,NaN\n", "finite"),
    ] {
        let err = Reference::parse(bad, "r.csv", "r").unwrap_err().to_string();
        assert!(err.contains(says) && err.contains("r.csv"), "{err}");
    }
}

#[test]
fn every_shipped_experiment_config_parses() {
    for dir in ["configs/paper", "configs/ablations", "configs/checks"] {
        for e in std::fs::read_dir(repo(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                ExperimentConfig::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            }
        }
    }
    // The authors' logged runs: independent, oracle and Z at E = 8, 16, 24, 1000 iterations each.
    let logs = sef::report::reference::Reference::load(&repo("configs/checks/authors-logs-map2.csv"), "logs").unwrap();
    assert_eq!(logs.runs.len(), 9);
    assert!(
        logs.runs
            .values()
            .all(|r| r.returns.len() == 1000 && r.env_steps.len() == 1000)
    );
}
