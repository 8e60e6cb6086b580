//! Folder kinds: every writing command against every kind of folder sef writes (recorded,
//! and as an older sef left it, without the record), and against folders inside them. A
//! command writes only into a new or empty folder or one of its own kind; any other is
//! refused naming the kind found, and is left byte for byte as it was.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::common::{copy_dir, output_text as text, repo, sef_command};

/// Every file under `dir` (and `dir` itself, if a file) with its bytes, by path.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(d: &Path, root: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        let Ok(entries) = std::fs::read_dir(d) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            let rel = p.strip_prefix(root).unwrap().to_path_buf();
            if p.is_dir() {
                out.insert(rel.join(""), Vec::new());
                walk(&p, root, out);
            } else {
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// Asserts that `dir` is as `before` ([`snapshot`]), naming the paths that changed.
fn assert_unchanged(dir: &Path, before: &BTreeMap<PathBuf, Vec<u8>>, output: &str) {
    let after = snapshot(dir);
    let changed: Vec<&PathBuf> = before
        .keys()
        .chain(after.keys())
        .filter(|p| before.get(*p) != after.get(*p))
        .collect();
    assert!(changed.is_empty(), "changed {changed:?} by a refused command: {output}");
}

fn sef(args: &[&str]) -> std::process::Output {
    sef_command().args(args).output().unwrap()
}

fn ok(args: &[&str]) {
    let o = sef(args);
    assert!(o.status.success(), "sef {}: {}", args.join(" "), text(&o));
}

/// The folders sef writes (under `kinds/`: one of each kind, and a folder of other files),
/// made once, with the run, map and experiment config the commands use.
struct Fixtures {
    root: tempfile::TempDir,
    run: PathBuf,
    map: String,
    experiment: PathBuf,
}

fn fixtures() -> Fixtures {
    let root = tempfile::tempdir().unwrap();
    let r = root.path();
    let map = repo("configs/maps/map1.toml").display().to_string();
    let s = |p: &Path| p.display().to_string();
    let run = r.join("run");
    ok(&[
        "train",
        "--quiet",
        "--map",
        &map,
        "--rollouts",
        "2",
        "--iterations",
        "3",
        "--out",
        &s(&run),
    ]);
    let experiment = r.join("experiment.toml");
    std::fs::write(
        &experiment,
        format!("name = \"kinds\"\nmap = {map:?}\nmethods = [\"z\"]\nrollouts = [2]\nseeds = [1]\niterations = 3\n"),
    )
    .unwrap();
    let kinds = r.join("kinds");
    ok(&[
        "experiment",
        "--quiet",
        &s(&experiment),
        "--out",
        &s(&kinds.join("experiment")),
    ]);
    ok(&["report", &s(&run), "--out", &s(&kinds.join("report"))]);
    ok(&["export", "--checkpoint", &s(&run), "--out", &s(&kinds.join("export"))]);
    ok(&[
        "show-policy",
        "--checkpoint",
        &s(&run),
        "--out",
        &s(&kinds.join("pictures")),
    ]);
    copy_dir(&run, &kinds.join("run"));
    std::fs::create_dir(kinds.join("foreign")).unwrap();
    std::fs::write(kinds.join("foreign").join("notes.txt"), "mine\n").unwrap();
    Fixtures {
        root,
        run,
        map,
        experiment,
    }
}

/// The writing commands, `{out}` standing for the folder written into, each with the kind it
/// writes (as messages name it).
fn commands(f: &Fixtures) -> Vec<(&'static str, Vec<String>)> {
    let run = f.run.display().to_string();
    let exp = f.experiment.display().to_string();
    let map = f.map.clone();
    let v = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    vec![
        (
            "a training run",
            v(&[
                "train",
                "--quiet",
                "--map",
                &map,
                "--rollouts",
                "2",
                "--iterations",
                "2",
                "--out",
                "{out}",
            ]),
        ),
        (
            "a training run",
            v(&[
                "train",
                "--quiet",
                "--map",
                &map,
                "--rollouts",
                "2",
                "--iterations",
                "2",
                "--force",
                "--out",
                "{out}",
            ]),
        ),
        (
            "a training run",
            v(&["train", "--quiet", "--resume", "{out}", "--iterations", "4"]),
        ),
        ("an experiment", v(&["experiment", "--quiet", &exp, "--out", "{out}"])),
        (
            "an experiment",
            v(&["experiment", "--quiet", &exp, "--force", "--out", "{out}"]),
        ),
        ("a report", v(&["report", &run, "--out", "{out}"])),
        ("a model export", v(&["export", "--checkpoint", &run, "--out", "{out}"])),
        (
            "pictures of maps or policies",
            v(&["show-policy", "--checkpoint", &run, "--out", "{out}"]),
        ),
        (
            "pictures of maps or policies",
            v(&["map", "show", &map, "--out", "{out}"]),
        ),
    ]
}

/// Runs `args` with `{out}` = `out`; returns whether it succeeded and its output.
fn run_into(args: &[String], out: &Path) -> (bool, String) {
    let out = out.display().to_string();
    let args: Vec<String> = args.iter().map(|a| a.replace("{out}", &out)).collect();
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = sef(&refs);
    (o.status.success(), format!("sef {}: {}", args.join(" "), text(&o)))
}

#[test]
fn no_command_changes_a_folder_of_a_kind_it_does_not_write() {
    let f = fixtures();
    let kinds = f.root.path().join("kinds");
    // (folder, the kind in words, whether its record is removed: a folder of an older sef)
    let mut cases: Vec<(&str, &str, bool)> = Vec::new();
    for (folder, what) in [
        ("run", "a training run"),
        ("experiment", "an experiment"),
        ("report", "a report"),
        ("export", "a model export"),
        ("pictures", "pictures of maps or policies"),
        ("run/checkpoint", "a run's checkpoint"),
        ("foreign", "files sef did not write"),
    ] {
        cases.push((folder, what, false));
        if !matches!(folder, "foreign" | "run/checkpoint") {
            cases.push((folder, what, true));
        }
    }
    let mut tried = 0;
    for (writes, args) in commands(&f) {
        for &(folder, what, legacy) in &cases {
            let case = f.root.path().join("case");
            if case.exists() {
                std::fs::remove_dir_all(&case).unwrap();
            }
            copy_dir(&kinds, &case);
            let top = folder.split('/').next().unwrap();
            if legacy {
                std::fs::remove_file(case.join(top).join(".sef-folder")).unwrap();
            }
            let before = snapshot(&case);
            let (succeeded, output) = run_into(&args, &case.join(folder));
            tried += 1;
            let own = what == writes && top == folder;
            if !own {
                assert!(!succeeded, "{output}");
                assert!(output.contains(&format!("holds {what}")), "{output}");
                assert_unchanged(&case, &before, &output);
                continue;
            }
            // Into a folder of its own kind: a fresh run is refused over a run without --force
            // (unchanged); everything else works.
            let fresh_without_force =
                args[0] == "train" && !args.contains(&"--force".to_string()) && !args.contains(&"--resume".to_string());
            if fresh_without_force {
                assert!(!succeeded && output.contains("holds a run already"), "{output}");
                assert_unchanged(&case, &before, &output);
            } else {
                assert!(succeeded, "{output}");
            }
        }
    }
    assert_eq!(tried, 9 * 12);
}

#[test]
fn a_new_folder_inside_a_checkpoint_an_export_pictures_or_an_experiment_is_refused_unless_it_may_sit_there() {
    let f = fixtures();
    let kinds = f.root.path().join("kinds");
    let mut tried = 0;
    for (writes, args) in commands(&f) {
        if args.contains(&"--resume".to_string()) {
            continue;
        }
        for outer in [
            "run",
            "experiment",
            "report",
            "export",
            "pictures",
            "run/checkpoint",
            "experiment/z-e2-s1",
        ] {
            let case = f.root.path().join("case");
            if case.exists() {
                std::fs::remove_dir_all(&case).unwrap();
            }
            copy_dir(&kinds, &case);
            let before = snapshot(&case);
            let (succeeded, output) = run_into(&args, &case.join(outer).join("new"));
            tried += 1;
            // Products nobody trains on may sit in a run's, an experiment's or a report's
            // folder; runs and experiments only in plain folders; nothing goes into a
            // checkpoint, an export or pictures.
            let product = matches!(writes, "a report" | "a model export" | "pictures of maps or policies");
            let may = product && matches!(outer, "run" | "experiment" | "report" | "experiment/z-e2-s1");
            if may {
                assert!(succeeded, "{output}");
            } else {
                assert!(!succeeded, "{output}");
                assert!(output.contains("is inside"), "{output}");
                assert_unchanged(&case, &before, &output);
            }
        }
    }
    assert_eq!(tried, 8 * 7);
}

#[test]
fn a_report_goes_into_the_folders_it_reports_or_a_report_folder_only() {
    let f = fixtures();
    let kinds = f.root.path().join("kinds");
    let s = |p: &Path| p.display().to_string();
    // Its own folders: a run's, an experiment's (the issue's `sef report A --out B`, B another
    // experiment, is refused by the matrix above).
    ok(&["report", &s(&kinds.join("run"))]);
    ok(&["report", &s(&kinds.join("experiment"))]);
    assert!(kinds.join("run").join("report.md").is_file());
    // The run still resumes, and its kind is unchanged.
    ok(&[
        "train",
        "--quiet",
        "--resume",
        &s(&kinds.join("run")),
        "--iterations",
        "4",
    ]);
    let record = std::fs::read_to_string(kinds.join("run").join(".sef-folder")).unwrap();
    assert!(record.contains("kind = \"run\""), "{record}");
}
