//! The `sef` binary as a user runs it.

use std::process::Output;

use super::common::{output_text as text, sef_command};

fn sef(args: &[&str]) -> Output {
    sef_command().args(args).output().expect("sef runs")
}

#[test]
fn map_check_passes_on_every_shipped_map() {
    for name in ["map1", "map1_v323", "map2", "map4_nowall"] {
        let o = sef(&["map", "check", &format!("configs/maps/{name}.toml")]);
        assert!(o.status.success(), "{}", text(&o));
        assert!(text(&o).contains("is a valid map"), "{}", text(&o));
    }
    let o = sef(&["map", "check", "configs/maps/map2.toml"]);
    let t = text(&o);
    assert!(
        t.contains("216 free cells, 4 tasks") && t.contains("region A: 113 cells"),
        "{t}"
    );
}

#[test]
fn bad_input_exits_non_zero_with_the_file_named() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "name = \"b\"\ngrid = \"\"\"\n####\n#0x#\n####\n\"\"\"\n").unwrap();
    let o = sef(&["map", "check", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let t = text(&o);
    assert!(
        t.contains("bad.toml: grid row 1, column 2: unknown character 'x'") && !t.contains("panicked"),
        "{t}"
    );
    let o = sef(&["train", "--method", "sarsa"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("invalid value 'sarsa'"), "{}", text(&o));
}

#[test]
fn train_writes_config_curves_and_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = sef(&[
        "train",
        "--map",
        "configs/maps/map2.toml",
        "--method",
        "z",
        "--rollouts",
        "2",
        "--iterations",
        "3",
        "--seed",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let curves = std::fs::read_to_string(out.join("curves.csv")).unwrap();
    let mut lines = curves.lines();
    assert!(
        lines
            .next()
            .unwrap()
            .starts_with("iteration,env_steps,task,redundant_steps,")
    );
    assert_eq!(lines.count(), 3 * 4);
    assert!(out.join("config.toml").is_file() && out.join("zmaps.csv").is_file());
    assert!(out.join("checkpoint/meta.json").is_file() && out.join("checkpoint/nets/z_2_3.bpk").is_file());
    // The written config is a valid config that reproduces the run's settings.
    let cfg = sef::TrainConfig::load(&out.join("config.toml")).unwrap();
    assert_eq!((cfg.rollouts, cfg.iterations, cfg.seed), (2, 3, 1));
}

#[test]
fn map_show_writes_the_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let o = sef(&[
        "map",
        "show",
        "configs/maps/map2.toml",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    for name in ["map", "regions", "oracle", "distance"] {
        let png = std::fs::read(dir.path().join(format!("{name}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG", "{name}");
        assert!(dir.path().join(format!("{name}.svg")).is_file());
    }
}

#[test]
fn bench_times_training_and_the_reference_of_a_case() {
    let o = sef(&["bench", "--only", "map1 z E=8", "--iterations", "4", "--warmup", "1"]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    let row = t
        .lines()
        .find(|l| l.starts_with("| map1 z E=8 |"))
        .unwrap_or_else(|| panic!("no row for the case: {t}"));
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    let (training, reference): (f64, f64) = (cells[2].parse().unwrap(), cells[9].parse().unwrap());
    assert!(training > 0.0 && reference > 0.0, "{row}");
    // The ratio of the unrounded medians; the cells are rounded to 0.1 ms.
    let ratio: f64 = cells[10].trim_end_matches('x').parse().unwrap();
    assert!(
        (ratio - reference / training).abs() <= 0.05 * reference / training + 0.05,
        "{row}"
    );
    assert_eq!(t.lines().filter(|l| l.starts_with("| map")).count(), 1, "{t}");
}

#[test]
fn bench_scale_times_a_generated_house_with_its_floor_and_peak_memory() {
    let o = sef(&[
        "bench",
        "--scale",
        "--only",
        "20x20",
        "--iterations",
        "2",
        "--warmup",
        "1",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    let row = t
        .lines()
        .find(|l| l.starts_with("| 20x20/4 z E=24 |"))
        .unwrap_or_else(|| panic!("no row for the case: {t}"));
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    let num = |i: usize| -> f64 {
        cells[i]
            .trim_end_matches('%')
            .parse()
            .unwrap_or_else(|_| panic!("{row}"))
    };
    // ms/it, env steps/s, peak MB, floor GFLOP: positive; no reference at scale.
    for i in [2, 7, 8, 11] {
        assert!(num(i) > 0.0, "column {i}: {row}");
    }
    assert_eq!((cells[9], cells[10]), ("-", "-"), "{row}");
    // 20x20 house, 4 tasks: 4 policies and 4 values on its cells and 6 Z networks.
    assert!((1.5..3.0).contains(&num(11)), "{row}");
}

#[test]
fn train_help_names_every_flag_with_the_config_defaults() {
    let o = sef(&["train", "--help"]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    let d = sef::TrainConfig::default();
    for (flag, default) in [
        ("--map", d.map.display().to_string()),
        ("--method", d.method.to_string()),
        ("--rollouts", d.rollouts.to_string()),
        ("--iterations", d.iterations.to_string()),
        ("--seed", d.seed.to_string()),
        ("--backend", d.backend.to_string()),
        ("--checkpoint-every", d.checkpoint_every.to_string()),
    ] {
        // The flag's help paragraph: from the flag to the next blank line.
        let at = t
            .find(&format!("      {flag} "))
            .unwrap_or_else(|| panic!("{flag} in {t}"));
        let help = &t[at..at + t[at..].find("\n\n").unwrap_or(t.len() - at)];
        assert!(
            help.contains(&format!("[default: {default}]")),
            "{flag} should show the config's default {default}: {help}"
        );
    }
    // Every flag of every command has a line of help.
    for command in [
        &["train"][..],
        &["experiment"],
        &["report"],
        &["eval"],
        &["export"],
        &["show-policy"],
        &["bench"],
        &["map", "check"],
        &["map", "house"],
        &["map", "show"],
    ] {
        let mut args = command.to_vec();
        args.push("--help");
        let t = text(&sef(&args));
        let lines: Vec<&str> = t.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            let trimmed = line.trim_start();
            let is_flag = trimmed.starts_with("--") || trimmed.starts_with("-h") || trimmed.starts_with('<');
            if is_flag && line.starts_with("  ") {
                let same_line = trimmed.split("  ").filter(|s| !s.trim().is_empty()).count() > 1;
                let next_line = lines.get(i + 1).is_some_and(|l| l.starts_with("          "));
                assert!(same_line || next_line, "{command:?}: no help for `{trimmed}`:\n{t}");
            }
        }
    }
}

#[test]
fn checkpoint_every_flag_reaches_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = sef(&[
        "train",
        "--map",
        "configs/maps/map1.toml",
        "--method",
        "independent",
        "--iterations",
        "3",
        "--rollouts",
        "2",
        "--checkpoint-every",
        "2",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let config = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(config.contains("checkpoint_every = 2"), "{config}");
    let o = sef(&["train", "--checkpoint-every", "0", "--iterations", "1"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("checkpoint_every"), "{}", text(&o));
}

#[test]
fn map_check_warns_when_episodes_are_too_short_for_the_paths() {
    // A corridor 59 cells long: the far end is 59 actions from the goal.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("long.toml");
    let wall = "#".repeat(62);
    std::fs::write(
        &path,
        format!(
            "name = \"long\"\ngrid = \"\"\"\n{wall}\n#0{}#\n{wall}\n\"\"\"\n",
            ".".repeat(59)
        ),
    )
    .unwrap();
    let file = path.to_str().unwrap();
    let t = text(&sef(&["map", "check", file]));
    assert!(
        t.contains("warning: task 0: the longest shortest path to the goal, 59 actions, exceeds max_steps = 50")
            && t.contains("raise `max_steps`")
            && t.contains("is a valid map"),
        "{t}"
    );
    let t = text(&sef(&["map", "check", file, "--max-steps", "60"]));
    assert!(!t.contains("warning"), "{t}");
    // The paper's maps fit their episodes.
    let t = text(&sef(&["map", "check", "configs/maps/map2.toml"]));
    assert!(!t.contains("warning"), "{t}");
}

#[test]
fn the_default_experiment_runs_from_any_folder_with_normalised_paths() {
    // One cell of the built-in experiment (shard 0 of 36), started outside the repository.
    let dir = tempfile::tempdir().unwrap();
    let o = sef_command()
        .current_dir(dir.path())
        .args(["experiment", "--shard", "0/36", "--out", "exp", "--quiet"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let config = std::fs::read_to_string(dir.path().join("exp/independent-e8-s1/config.toml")).unwrap();
    let map = config.lines().find(|l| l.starts_with("map = ")).unwrap();
    assert!(
        map.ends_with("configs/maps/map1.toml\"") && !map.contains(".."),
        "{map}"
    );
}

#[test]
fn threads_flag_changes_nothing_but_speed() {
    let dir = tempfile::tempdir().unwrap();
    let curves = |threads: &str| {
        let out = dir.path().join(format!("t{threads}"));
        let o = sef(&[
            "--threads",
            threads,
            "train",
            "--map",
            "configs/maps/map2.toml",
            "--method",
            "oracle",
            "--rollouts",
            "3",
            "--iterations",
            "15",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        std::fs::read_to_string(out.join("curves.csv")).unwrap()
    };
    assert_eq!(curves("1"), curves("2"));
}
