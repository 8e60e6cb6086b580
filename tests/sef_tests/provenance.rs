//! Provenance: a result knows what made it. Experiment folders are bound to their settings,
//! runs are identified by what they are, reports count each run once and never mix settings,
//! shards share one folder, and exports never land on a run.

use std::path::{Path, PathBuf};
use std::process::Stdio;

use sef::experiment::{self, ExperimentConfig, Shard};

use super::common::{copy_dir, output_text, repo, sef_command, wait_for_sigint_handler, wait_until};

/// A small experiment on map 1 (`extra` appended to its text), parsed as if from `configs/`.
fn small(extra: &str) -> sef::Result<ExperimentConfig> {
    let text = format!(
        "name = \"small\"\nmap = \"maps/map1.toml\"\nmethods = [\"z\"]\nrollouts = [2]\nseeds = [1]\niterations = 3\n{extra}\n[train]\nhidden = [16]\ncheckpoint_every = 2\nzmap_every = 2\n"
    );
    ExperimentConfig::parse(&text, "small.toml", &repo("configs"))
}

fn run_all(cfg: &ExperimentConfig, out: &Path) -> sef::Result<experiment::Ran> {
    experiment::run(cfg, out, 2, Shard::ALL, false, &sef::Stop::new())
}

/// Whether some warning of `report` holds every one of `parts`.
fn warned(report: &experiment::Report, parts: &[&str]) -> bool {
    report.warnings.iter().any(|w| parts.iter().all(|p| w.contains(p)))
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn an_edited_experiment_is_refused_before_any_work_naming_the_changed_keys() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exp");
    run_all(&small("").unwrap(), &out).unwrap();
    let curves = read(&out.join("z-e2-s1/curves.csv"));
    // Another learning rate for the cell the folder holds: refused, the key named with both
    // values, and the way out.
    let mut edited = small("").unwrap();
    edited.train.insert("lr_policy".into(), 0.05.into());
    let err = run_all(&edited, &out).unwrap_err().to_string();
    assert!(
        err.contains("holds runs with other settings: lr_policy: 0.005 -> 0.05"),
        "{err}"
    );
    assert!(err.contains("--out") && err.contains("--force"), "{err}");
    // Another experiment into the folder: refused too.
    let other = ExperimentConfig {
        name: "other".into(),
        ..small("").unwrap()
    };
    let err = run_all(&other, &out).unwrap_err().to_string();
    assert!(
        err.contains("holds experiment `small` (its cells.toml says)") && err.contains("not `other`"),
        "{err}"
    );
    // Fewer iterations than the folder's runs have: refused.
    let shorter = ExperimentConfig {
        iterations: 2,
        ..small("").unwrap()
    };
    let err = run_all(&shorter, &out).unwrap_err().to_string();
    assert!(err.contains("iterations: 3 -> 2"), "{err}");
    // Nothing was touched by the refusals.
    assert_eq!(read(&out.join("z-e2-s1/curves.csv")), curves);
    // More seeds and another E only add cells, and the folder's records describe the union.
    let more = ExperimentConfig {
        seeds: vec![2],
        rollouts: vec![2, 3],
        ..small("").unwrap()
    };
    let mut ran = run_all(&more, &out).unwrap().done;
    ran.sort();
    assert_eq!(ran, ["z-e2-s2", "z-e3-s2"]);
    let held: ExperimentConfig = toml::from_str(&read(&out.join("experiment.toml"))).unwrap();
    assert_eq!((held.seeds, held.rollouts), (vec![1, 2], vec![2, 3]));
    let record = read(&out.join("cells.toml"));
    for cell in ["z-e2-s1", "z-e2-s2", "z-e3-s2"] {
        assert!(record.contains(&format!("[cells.{cell}]")), "{record}");
    }
    // The report warns of the cells the union grid lacks (seed 1 at E = 3).
    let report = experiment::report(std::slice::from_ref(&out), &out, &sef::Stop::new()).unwrap();
    assert!(
        warned(&report, &["incomplete", "z-e3-s1 (not run)"]),
        "{:?}",
        report.warnings
    );
    assert!(read(&out.join("report.md")).contains("z-e3-s1 (not run)"));
}

#[test]
fn raising_the_iterations_continues_every_run_to_the_runs_trained_that_long() {
    let dir = tempfile::tempdir().unwrap();
    let (grown, straight) = (dir.path().join("grown"), dir.path().join("straight"));
    let cfg = |iterations| ExperimentConfig {
        iterations,
        methods: vec![sef::Method::Oracle, sef::Method::Z],
        ..small("").unwrap()
    };
    run_all(&cfg(3), &grown).unwrap();
    let ran = run_all(&cfg(7), &grown).unwrap();
    assert_eq!(ran.done.len(), 2);
    run_all(&cfg(7), &straight).unwrap();
    for cell in ["oracle-e2-s1", "z-e2-s1"] {
        for file in ["curves.csv", "zmaps.csv"] {
            let (a, b) = (grown.join(cell).join(file), straight.join(cell).join(file));
            if b.exists() {
                assert_eq!(read(&a), read(&b), "{cell}/{file}");
            }
        }
        assert_eq!(experiment::completed(&grown.join(cell)), 7);
        assert!(read(&grown.join(cell).join("config.toml")).contains("iterations = 7"));
    }
    let held: ExperimentConfig = toml::from_str(&read(&grown.join("experiment.toml"))).unwrap();
    assert_eq!(held.iterations, 7);
}

#[test]
fn every_cell_is_checked_before_the_first_run_trains() {
    let one_task = "name = \"t\"\ngrid = \"\"\"\n######\n#....#\n#.0..#\n######\n\"\"\"\n";
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("one.toml"), one_task).unwrap();
    let exp = |methods: &str, extra: &str| {
        let text = format!(
            "name = \"x\"\nmap = \"one.toml\"\nmethods = {methods}\nrollouts = [2]\nseeds = [1]\niterations = 2\n{extra}"
        );
        ExperimentConfig::parse(&text, "x.toml", dir.path())
            .map(|_| ())
            .unwrap_err()
            .to_string()
    };
    // Z needs two tasks, on a map with one, whichever method comes first.
    let err = exp("[\"independent\", \"z\"]", "");
    assert!(err.contains("run z-e2-s1") && err.contains("has one task"), "{err}");
    // The oracle of a map's regions, on a map without: refused for the oracle's cells.
    let err = exp("[\"independent\", \"oracle\"]", "[train]\noracle = \"regions\"\n");
    assert!(
        err.contains("run oracle-e2-s1") && err.contains("has no regions"),
        "{err}"
    );
    // A report pair the map does not have.
    let err = ExperimentConfig::parse(
        "name = \"x\"\nmap = \"maps/map1.toml\"\nmethods = [\"z\"]\nrollouts = [2]\nseeds = [1]\niterations = 2\n[report]\npair = [0, 5]\n",
        "x.toml",
        &repo("configs"),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("report.pair") && err.contains("got [0, 5]"), "{err}");
}

/// Runs `sef` with `args` to completion.
fn sef(args: &[&str]) -> std::process::Output {
    sef_command().args(args).output().unwrap()
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Writes experiment file `dir/NAME.toml` on shipped map `map` with the rest of its text.
fn experiment_file(dir: &Path, name: &str, map: &str, rest: &str) -> PathBuf {
    let file = dir.join(format!("{name}.toml"));
    let map = repo(&format!("configs/maps/{map}.toml"));
    std::fs::write(&file, format!("name = \"{name}\"\nmap = {map:?}\n{rest}")).unwrap();
    file
}

#[test]
fn two_shards_train_into_one_folder_at_once_and_report_the_whole_grid() {
    let dir = tempfile::tempdir().unwrap();
    let file = experiment_file(
        dir.path(),
        "two",
        "map1",
        "methods = [\"independent\", \"z\"]\nrollouts = [2]\nseeds = [1, 2]\niterations = 300\n[train]\nhidden = [16]\ncheckpoint_every = 50\nzmap_every = 50\n",
    );
    let out = dir.path().join("shared");
    let shard = |i: usize| {
        sef_command()
            .args([
                "--threads",
                "1",
                "experiment",
                path(&file),
                "--quiet",
                "--out",
                path(&out),
            ])
            .args(["--shard", &format!("{i}/2")])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (shard(0), shard(1));
    // While they train, a report is a consistent partial one (or finds no runs yet).
    let partial = sef(&["report", path(&out), "--out", path(&dir.path().join("partial"))]);
    let text = output_text(&partial);
    assert!(!text.contains("panicked"), "{text}");
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    assert!(a.status.success(), "{}", output_text(&a));
    assert!(b.status.success(), "{}", output_text(&b));
    let report = sef(&["report", path(&out)]);
    assert!(report.status.success(), "{}", output_text(&report));
    assert!(!output_text(&report).contains("warning"), "{}", output_text(&report));
    let summary = read(&out.join("summary.csv"));
    let seeds: Vec<&str> = summary.lines().skip(1).map(|l| l.split(',').nth(3).unwrap()).collect();
    assert_eq!(seeds, ["2", "2"], "{summary}");
    let record = read(&out.join("cells.toml"));
    assert_eq!(record.matches("[cells.").count(), 4, "{record}");
}

fn seeds_column(out: &Path) -> Vec<String> {
    read(&out.join("summary.csv"))
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(3).unwrap().to_string())
        .collect()
}

#[test]
fn a_run_reached_twice_counts_once_and_two_runs_of_one_cell_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (exp, copy) = (dir.path().join("exp"), dir.path().join("copy"));
    let cfg = ExperimentConfig {
        seeds: vec![1, 2],
        ..small("").unwrap()
    };
    run_all(&cfg, &exp).unwrap();
    // A copied shard folder, a link to the folder, and `..`: still two seeds.
    copy_dir(&exp, &copy);
    std::os::unix::fs::symlink(&exp, dir.path().join("link")).unwrap();
    let out = dir.path().join("report");
    let dirs: Vec<PathBuf> = vec![
        exp.clone(),
        copy.clone(),
        dir.path().join("link"),
        exp.join("z-e2-s1").join(".."),
    ];
    let report = experiment::report(&dirs, &out, &sef::Stop::new()).unwrap();
    assert_eq!(seeds_column(&out), ["2"]);
    // The copy's two runs count once each; the link and `..` are one folder, read once; and
    // the copy's grid is complete through the original's runs.
    let count = |what: &str| report.warnings.iter().filter(|w| w.contains(what)).count();
    assert_eq!(count("counted once"), 2, "{:?}", report.warnings);
    assert_eq!(count("are one folder; read once"), 4, "{:?}", report.warnings);
    assert_eq!(count("incomplete"), 0, "{:?}", report.warnings);
    // A copy in a folder whose name reads as a variant is still the same run: once.
    let odd = dir.path().join("odd");
    copy_dir(&exp.join("z-e2-s1"), &odd.join("z-bak-e2-s1"));
    let report = experiment::report(&[exp.clone(), odd], &out, &sef::Stop::new()).unwrap();
    assert_eq!(
        read(&out.join("summary.csv")).lines().count(),
        2,
        "{:?}",
        report.warnings
    );
    assert_eq!(seeds_column(&out), ["2"]);
    // Folders moved aside by --force are not runs of the experiment.
    copy_dir(&exp.join("z-e2-s2"), &exp.join("z-e2-s2.old-1"));
    experiment::report(std::slice::from_ref(&exp), &out, &sef::Stop::new()).unwrap();
    assert_eq!(seeds_column(&out), ["2"]);
    // The copy's seed 2 retrained with another learning rate: two different runs of one
    // cell, refused with both folders and the key.
    let cell = copy.join("z-e2-s2");
    let mut config = sef::TrainConfig::load(&cell.join("config.toml")).unwrap();
    config.lr_policy = 0.05;
    std::fs::remove_dir_all(&cell).unwrap();
    sef::Run::new(config)
        .unwrap()
        .train(&cell, &sef::Stop::new(), &mut |_, _| {})
        .unwrap();
    // The copy is an experiment folder: its record names the cell's run, so the retrained
    // one is refused as not the cell's.
    let err = experiment::report(&[exp.clone(), copy.clone()], &out, &sef::Stop::new())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("is not the run") && err.contains("lr_policy: 0.005 -> 0.05"),
        "{err}"
    );
    // Collected by hand (no record): two different runs of one cell.
    std::fs::remove_file(copy.join("cells.toml")).unwrap();
    std::fs::remove_file(copy.join("experiment.toml")).unwrap();
    let err = experiment::report(&[exp.clone(), copy.clone()], &out, &sef::Stop::new())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("two different runs") && err.contains("lr_policy: 0.0") && err.contains("copy/z-e2-s2"),
        "{err}"
    );
    // Alone, the copy averages seed 1 with a seed 2 of other settings: refused as well.
    let err = experiment::report(std::slice::from_ref(&copy), &out, &sef::Stop::new())
        .unwrap_err()
        .to_string();
    assert!(err.contains("cannot be averaged") && err.contains("lr_policy"), "{err}");
    // And in the experiment folder, a cell retrained by hand is not its cell's run.
    std::fs::remove_dir_all(exp.join("z-e2-s2")).unwrap();
    std::fs::rename(&cell, exp.join("z-e2-s2")).unwrap();
    let err = experiment::report(std::slice::from_ref(&exp), &out, &sef::Stop::new())
        .unwrap_err()
        .to_string();
    assert!(err.contains("lr_policy"), "{err}");
}

#[test]
fn maps_are_compared_by_content_not_by_file_name() {
    let dir = tempfile::tempdir().unwrap();
    let map1 =
        read(&repo("configs/maps/map1.toml")).replace("../starts/", &format!("{}/", repo("configs/starts").display()));
    let train = |map_text: &str, file: &str, out: &str, seed: u64| {
        let map = dir.path().join(file);
        std::fs::create_dir_all(map.parent().unwrap()).unwrap();
        std::fs::write(&map, map_text).unwrap();
        let config = sef::TrainConfig {
            map,
            method: sef::Method::Independent,
            rollouts: 2,
            iterations: 2,
            seed,
            hidden: vec![8],
            ..sef::TrainConfig::default()
        };
        sef::Run::new(config)
            .unwrap()
            .train(&dir.path().join(out), &sef::Stop::new(), &mut |_, _| {})
            .unwrap();
        // The map file may change or go after training: the run knows its map by content.
        std::fs::remove_file(dir.path().join(file)).unwrap();
    };
    train(&map1, "a/map.toml", "runs/r1", 1);
    train(&map1, "b/renamed.toml", "runs/r2", 2);
    let out = dir.path().join("report");
    experiment::report(&[dir.path().join("runs")], &out, &sef::Stop::new()).unwrap();
    assert_eq!(seeds_column(&out), ["2"]);
    // Another map under a file name used before: refused.
    let edited = map1.replace("name = \"", "name = \"edited ");
    train(&edited, "a/map.toml", "runs/r3", 3);
    let err = experiment::report(&[dir.path().join("runs")], &out, &sef::Stop::new())
        .unwrap_err()
        .to_string();
    assert!(err.contains("different maps") && err.contains("edited"), "{err}");
}

#[test]
fn resume_refuses_an_edited_config_and_trains_further_when_asked() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let map = repo("configs/maps/map1.toml");
    let train = sef(&[
        "train",
        "--quiet",
        "--map",
        path(&map),
        "--method",
        "z",
        "--rollouts",
        "2",
        "--iterations",
        "3",
        "--out",
        path(&out),
    ]);
    assert!(train.status.success(), "{}", output_text(&train));
    let config = read(&out.join("config.toml"));
    std::fs::write(
        out.join("config.toml"),
        config.replace("lr_value = 0.005", "lr_value = 0.5"),
    )
    .unwrap();
    let refused = sef(&["train", "--resume", path(&out)]);
    assert_eq!(refused.status.code(), Some(1));
    let text = output_text(&refused);
    assert!(
        text.contains("lr_value: 0.005 -> 0.5") && text.contains("edited since the checkpoint"),
        "{text}"
    );
    // More iterations in config.toml is no edit of what the run is: it trains on.
    std::fs::write(
        out.join("config.toml"),
        config.replace("iterations = 3", "iterations = 5"),
    )
    .unwrap();
    let resumed = sef(&["train", "--quiet", "--resume", path(&out)]);
    assert!(resumed.status.success(), "{}", output_text(&resumed));
    assert_eq!(experiment::completed(&out), 5);
    // The run is the one trained for 5 iterations from the start.
    let straight = dir.path().join("straight");
    let run = sef(&[
        "train",
        "--quiet",
        "--map",
        path(&map),
        "--method",
        "z",
        "--rollouts",
        "2",
        "--iterations",
        "5",
        "--out",
        path(&straight),
    ]);
    assert!(run.status.success(), "{}", output_text(&run));
    assert_eq!(read(&out.join("curves.csv")), read(&straight.join("curves.csv")));
    assert_eq!(read(&out.join("run.toml")), read(&straight.join("run.toml")));
}

#[test]
fn a_run_with_a_start_table_keeps_it_wherever_the_run_goes() {
    let dir = tempfile::tempdir().unwrap();
    // A map and its start table in a folder of their own, trained, then both deleted.
    let maps = dir.path().join("maps");
    std::fs::create_dir_all(&maps).unwrap();
    std::fs::copy(repo("configs/starts/map1.txt"), maps.join("starts.txt")).unwrap();
    let text = read(&repo("configs/maps/map1.toml")).replace("../starts/map1.txt", "starts.txt");
    std::fs::write(maps.join("map.toml"), text).unwrap();
    let config = sef::TrainConfig {
        map: maps.join("map.toml"),
        method: sef::Method::Z,
        rollouts: 2,
        iterations: 4,
        starts: sef::config::Starts::Table,
        hidden: vec![8],
        checkpoint_every: 2,
        ..sef::TrainConfig::default()
    };
    let (straight, moved) = (dir.path().join("straight"), dir.path().join("moved"));
    sef::Run::new(config.clone())
        .unwrap()
        .train(&straight, &sef::Stop::new(), &mut |_, _| {})
        .unwrap();
    let mut half = sef::Run::new(sef::TrainConfig {
        iterations: 2,
        ..config
    })
    .unwrap();
    half.train(&moved, &sef::Stop::new(), &mut |_, _| {}).unwrap();
    assert!(read(&moved.join("run.toml")).contains("start_table_hash"));
    std::fs::remove_dir_all(&maps).unwrap();
    // Resumed and evaluated without the table's file: the checkpoint's copy is used.
    let resumed = sef(&["train", "--quiet", "--resume", path(&moved), "--iterations", "4"]);
    assert!(resumed.status.success(), "{}", output_text(&resumed));
    assert_eq!(read(&moved.join("curves.csv")), read(&straight.join("curves.csv")));
    let eval = sef(&["eval", "--checkpoint", path(&moved), "--episodes", "3"]);
    assert!(eval.status.success(), "{}", output_text(&eval));
}

#[test]
fn export_writes_only_into_a_new_folder_or_over_an_export() {
    let dir = tempfile::tempdir().unwrap();
    let (run, other) = (dir.path().join("run"), dir.path().join("other"));
    for out in [&run, &other] {
        let config = sef::TrainConfig {
            map: repo("configs/maps/map1.toml"),
            rollouts: 2,
            iterations: 2,
            hidden: vec![8],
            ..sef::TrainConfig::default()
        };
        sef::Run::new(config)
            .unwrap()
            .train(out, &sef::Stop::new(), &mut |_, _| {})
            .unwrap();
    }
    let before = read(&run.join("checkpoint/meta.json"));
    for (target, why) in [
        (&run, "holds a training run, not a model export"),
        (
            &run.join("checkpoint").to_path_buf(),
            "holds a run's checkpoint, not a model export",
        ),
        (&other, "holds a training run, not a model export"),
    ] {
        let o = sef(&["export", "--checkpoint", path(&run), "--out", path(target)]);
        assert_eq!(o.status.code(), Some(1), "{}", output_text(&o));
        assert!(output_text(&o).contains(why), "{}", output_text(&o));
    }
    assert_eq!(read(&run.join("checkpoint/meta.json")), before);
    // A folder of other files is refused too; a new folder and an earlier export are fine.
    let stuff = dir.path().join("stuff");
    std::fs::create_dir_all(&stuff).unwrap();
    std::fs::write(stuff.join("notes.txt"), "mine").unwrap();
    let o = sef(&["export", "--checkpoint", path(&run), "--out", path(&stuff)]);
    assert_eq!(o.status.code(), Some(1), "{}", output_text(&o));
    assert_eq!(read(&stuff.join("notes.txt")), "mine");
    let model = dir.path().join("model");
    for source in [&run, &other] {
        let o = sef(&["export", "--checkpoint", path(source), "--out", path(&model)]);
        assert!(o.status.success(), "{}", output_text(&o));
    }
    let mut names: Vec<String> = std::fs::read_dir(&model)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, [".sef-folder", "checkpoint", "config.toml", "run.toml"]);
    assert_eq!(read(&model.join("run.toml")), read(&other.join("run.toml")));
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn a_cell_another_process_trains_is_left_to_it_and_said() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exp");
    let cfg = ExperimentConfig {
        seeds: vec![1, 2],
        ..small("").unwrap()
    };
    // This process holds seed 2's folder, as another sef (a shard that bound the folder
    // first) would while training it.
    sef::kind::mark(&out, sef::kind::Kind::Experiment).unwrap();
    let held = sef::files::lock_folder(&out.join("z-e2-s2")).unwrap();
    let err = run_all(&cfg, &out).unwrap_err();
    assert!(matches!(err, sef::Error::Busy(_)), "{err}");
    assert!(
        err.to_string().contains("(z-e2-s2)") && err.to_string().contains("another sef process"),
        "{err}"
    );
    assert_eq!(experiment::completed(&out.join("z-e2-s1")), 3);
    drop(held);
    assert_eq!(run_all(&cfg, &out).unwrap().done, ["z-e2-s2"]);
}

#[test]
fn an_interrupted_experiment_starts_none_of_the_queued_cells() {
    let dir = tempfile::tempdir().unwrap();
    let file = experiment_file(
        dir.path(),
        "four",
        "map2",
        "methods = [\"z\"]\nrollouts = [8]\nseeds = [1, 2, 3, 4]\niterations = 2000\n",
    );
    let out = dir.path().join("exp");
    let child = sef_command()
        .args([
            "--threads",
            "1",
            "experiment",
            path(&file),
            "--quiet",
            "--jobs",
            "1",
            "--out",
            path(&out),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Once the first cell trains, Ctrl-C.
    let first = out.join("z-e8-s1").join("config.toml");
    wait_for_sigint_handler(child.id());
    wait_until("the first cell", || first.exists());
    let sent = std::time::Instant::now();
    let kill = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", output_text(&o));
    // Within its first cell's next iteration, far from the minutes the cells would take.
    assert!(sent.elapsed().as_secs_f64() < 10.0, "took {:?}", sent.elapsed());
    let started: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("z-"))
        .collect();
    assert_eq!(started, ["z-e8-s1"], "{}", output_text(&o));
    assert!(experiment::completed(&out.join("z-e8-s1")) > 0);
}

#[test]
fn an_experiment_folder_never_comes_to_hold_a_mix() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exp");
    run_all(&small("").unwrap(), &out).unwrap();
    // New cells (another seed) with another learning rate: refused before any work.
    let mut edited = ExperimentConfig {
        seeds: vec![2],
        ..small("").unwrap()
    };
    edited.train.insert("lr_policy".into(), 0.05.into());
    let err = run_all(&edited, &out).unwrap_err().to_string();
    assert!(err.contains("lr_policy: 0.005 -> 0.05"), "{err}");
    assert!(!out.join("z-e2-s2").exists());
    // The folder's experiment.toml (rewritten when cells are added) reruns it from
    // anywhere: its map is relative to it.
    let more = ExperimentConfig {
        seeds: vec![1, 2],
        ..small("").unwrap()
    };
    assert_eq!(run_all(&more, &out).unwrap().done, ["z-e2-s2"]);
    let held = ExperimentConfig::load(&out.join("experiment.toml")).unwrap();
    assert_eq!(held.seeds, [1, 2]);
    assert!(run_all(&held, &out).unwrap().done.is_empty());
    // An experiment into a run folder is refused.
    let err = run_all(&small("").unwrap(), &out.join("z-e2-s1"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("holds a training run, not an experiment"), "{err}");
    // --force refuses while another process trains a cell (held here), and leaves it.
    let held_cell = sef::files::lock_folder(&out.join("z-e2-s1")).unwrap();
    let err = experiment::move_aside(&out).unwrap_err();
    assert!(matches!(err, sef::Error::Busy(_)), "{err}");
    assert!(out.join("cells.toml").is_file());
    drop(held_cell);
    let aside = experiment::move_aside(&out).unwrap();
    assert!(aside.ends_with("exp.old-1") && !out.exists());
}

#[test]
fn a_report_says_what_it_cut_what_is_not_the_experiment_and_what_was_edited() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exp");
    let cfg = ExperimentConfig {
        seeds: vec![1, 2],
        iterations: 6,
        ..small("").unwrap()
    };
    run_all(&cfg, &out).unwrap();
    // A short run of another seed dropped into the folder by hand.
    let mut stray = sef::TrainConfig::load(&out.join("z-e2-s1/config.toml")).unwrap();
    (stray.seed, stray.iterations) = (3, 2);
    sef::Run::new(stray)
        .unwrap()
        .train(&out.join("z-e2-s3"), &sef::Stop::new(), &mut |_, _| {})
        .unwrap();
    let report = experiment::report(std::slice::from_ref(&out), &out, &sef::Stop::new()).unwrap();
    assert!(
        warned(&report, &["z-e2-s3 is not a cell of the experiment"]),
        "{:?}",
        report.warnings
    );
    assert!(
        warned(
            &report,
            &["have 2 to 6 iterations: the group is reported over its first 2"]
        ),
        "{:?}",
        report.warnings
    );
    std::fs::remove_dir_all(out.join("z-e2-s3")).unwrap();
    // An experiment.toml edited by hand no longer describes the runs: said, and report.md
    // quotes the settings the runs have.
    let path = out.join("experiment.toml");
    std::fs::write(&path, read(&path).replace("hidden = [16]", "hidden = [64]")).unwrap();
    let report = experiment::report(std::slice::from_ref(&out), &out, &sef::Stop::new()).unwrap();
    assert!(
        warned(&report, &["does not describe the runs", "hidden: [16] -> [64]"]),
        "{:?}",
        report.warnings
    );
    assert!(read(&out.join("report.md")).contains("## The runs' settings\n"));
    // Never into a checkpoint folder, which the next save replaces.
    let err = experiment::report(
        std::slice::from_ref(&out),
        &out.join("z-e2-s1/checkpoint"),
        &sef::Stop::new(),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("holds a run's checkpoint, not a report"), "{err}");
}

#[test]
fn a_run_folder_without_its_run_toml_is_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exp");
    run_all(&small("").unwrap(), &out).unwrap();
    let run = out.join("z-e2-s1");
    assert!(sef::report::load_run(&run).is_ok());
    std::fs::remove_file(run.join("run.toml")).unwrap();
    let err = sef::report::load_run(&run).unwrap_err().to_string();
    assert!(err.contains("z-e2-s1/run.toml: missing"), "{err}");
    // The experiment's report names it too, rather than reporting without the run.
    let err = experiment::report(std::slice::from_ref(&out), &out, &sef::Stop::new())
        .unwrap_err()
        .to_string();
    assert!(err.contains("run.toml: missing"), "{err}");
}

#[test]
fn a_groups_summary_row_is_the_same_in_every_report_that_holds_its_runs() {
    let dir = tempfile::tempdir().unwrap();
    let all = dir.path().join("all");
    let cfg = small("").unwrap();
    let cfg = ExperimentConfig {
        methods: sef::Method::ALL.to_vec(),
        seeds: vec![1, 2, 3],
        ..cfg
    };
    run_all(&cfg, &all).unwrap();
    // A second report of two of the four methods: the same runs, copied.
    let two = dir.path().join("two");
    for method in ["independent", "z"] {
        for seed in 1..=3 {
            let cell = format!("{method}-e2-s{seed}");
            std::fs::create_dir_all(two.join(&cell)).unwrap();
            for f in ["config.toml", "run.toml", "curves.csv", "zmaps.csv"] {
                let from = all.join(&cell).join(f);
                if from.is_file() {
                    std::fs::copy(&from, two.join(&cell).join(f)).unwrap();
                }
            }
        }
    }
    let stop = sef::Stop::new();
    experiment::report(std::slice::from_ref(&all), &all, &stop).unwrap();
    experiment::report(std::slice::from_ref(&two), &two, &stop).unwrap();
    let rows = |folder: &Path| -> Vec<String> {
        read(&folder.join("summary.csv"))
            .lines()
            .filter(|l| l.starts_with("independent,") || l.starts_with("z,"))
            .map(str::to_string)
            .collect()
    };
    let (of_four, of_two) = (rows(&all), rows(&two));
    assert_eq!(of_four.len(), 2);
    assert_eq!(of_four, of_two);
    // The intervals are real ones (three seeds), not the mean repeated.
    let fields: Vec<&str> = of_four[0].split(',').collect();
    assert!(fields[6] != fields[7], "{}", of_four[0]);
}

#[test]
fn two_variants_of_the_same_settings_are_refused_when_the_config_is_read() {
    let err = small("[variants.a]\nz_c = 0.1\n[variants.b]\nz_c = 0.1\n")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("[variants.b]") && err.contains("the same settings as [variants.a]"),
        "{err}"
    );
    // The same value written another way (the default spelt out) is the same settings too.
    let err = small("[variants.a]\n[variants.b]\nz_c = 0.3\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("the same settings as [variants.a]"), "{err}");
    assert!(small("[variants.a]\nz_c = 0.1\n[variants.b]\nz_c = 0.2\n").is_ok());
}

#[test]
fn a_hand_edited_cells_toml_is_named_key_by_key_and_the_runs_own_records_are_read() {
    let dir = tempfile::tempdir().unwrap();
    let exp = dir.path().join("exp");
    let cfg = ExperimentConfig {
        seeds: vec![1, 2],
        ..small("").unwrap()
    };
    run_all(&cfg, &exp).unwrap();
    let cells = exp.join("cells.toml");
    let intact = read(&cells);
    let id = sef::provenance::ExperimentRecord::load(&exp).unwrap().unwrap().cells["z-e2-s2"]
        .id
        .clone();
    // cells.toml with the line of `key` given `value`.
    let line = |key: &str, value: &str| {
        let lines: Vec<String> = intact
            .lines()
            .map(|l| {
                if l.starts_with(&format!("{key} = ")) {
                    format!("{key} = {value}")
                } else {
                    l.to_string()
                }
            })
            .collect();
        lines.join("\n") + "\n"
    };
    // (the edit, what the report and the refusal must name: cells.toml's value -> the runs')
    for (edited, named) in [
        (
            intact.replace("lr_policy = 0.005", "lr_policy = 0.5"),
            "lr_policy: 0.5 -> 0.005 (2 cells",
        ),
        (
            intact.replace("hidden = [16]", "hidden = [64]"),
            "hidden: [64] -> [16] (2 cells",
        ),
        (
            intact.replace(&id, "0000000000000000"),
            &*format!("id: 0000000000000000 -> {id} (cell z-e2-s2"),
        ),
        (
            intact.replace("[cells.z-e2-s1]", "[cells.z-e2-s9]"),
            "name: z-e2-s9 -> z-e2-s1 (cell z-e2-s1",
        ),
        (intact.replacen("seed = 2", "seed = 5", 1), "seed: 5 -> 2 (cell z-e2-s2"),
        // What the cells share, checked against the runs' own records too.
        (
            line("map_hash", "\"0000000000000000\""),
            "map_hash: \"0000000000000000\" -> ",
        ),
        (line("variants", "true"), "variants: true -> false"),
        (
            intact[..intact.find("[cells.z-e2-s2]").unwrap()].to_string(),
            "[cells.z-e2-s2]: (none) -> its run's",
        ),
    ] {
        assert_ne!(edited, intact);
        std::fs::write(&cells, &edited).unwrap();
        let report = experiment::report(std::slice::from_ref(&exp), &exp, &sef::Stop::new()).unwrap();
        assert!(
            warned(&report, &["cells.toml was edited by hand", named]),
            "{named}: {:?}",
            report.warnings
        );
        // experiment.toml is not blamed, no cell is called missing, and report.md quotes the
        // settings the runs have.
        assert!(!warned(&report, &["experiment.toml"]), "{:?}", report.warnings);
        assert!(!warned(&report, &["incomplete"]), "{:?}", report.warnings);
        let md = read(&exp.join("report.md"));
        let settings = md.split("## The runs' settings").nth(1).unwrap();
        assert!(
            settings.contains("lr_policy = 0.005") && settings.contains("hidden = [16]"),
            "{settings}"
        );
        // A rerun into the folder is refused, naming the same edit, and changes nothing.
        let err = run_all(&cfg, &exp).unwrap_err().to_string();
        assert!(err.contains(named) && err.contains("undo the edit"), "{err}");
        assert_eq!(read(&cells), edited);
    }
    // What no run can tell (the iterations, the name, the grid): the two records' word
    // against each other, named as an edit of one of them, and a rerun refused.
    for (key, value, named) in [
        ("iterations", "5", "iterations: 5 -> 3"),
        ("name", "\"renamed\"", "name: renamed -> small"),
    ] {
        let edited = line(key, value);
        std::fs::write(&cells, &edited).unwrap();
        let report = experiment::report(std::slice::from_ref(&exp), &exp, &sef::Stop::new()).unwrap();
        assert!(warned(&report, &["disagree", named]), "{named}: {:?}", report.warnings);
        let err = run_all(&cfg, &exp).unwrap_err().to_string();
        assert!(err.contains("disagree") && err.contains(named), "{err}");
        assert_eq!(read(&cells), edited);
    }
    std::fs::write(&cells, &intact).unwrap();
    assert!(run_all(&cfg, &exp).unwrap().done.is_empty());
}
