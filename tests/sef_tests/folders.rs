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
            if let Ok(target) = std::fs::read_link(&p) {
                // A link: where it points.
                out.insert(rel, target.display().to_string().into_bytes());
            } else if p.is_dir() {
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

/// `sef train` of a small fresh run on `map` into `out`, with `extra` flags.
fn fresh(map: &str, extra: &[&str], out: &str) -> Vec<String> {
    let mut args: Vec<String> = ["train", "--quiet", "--map", map, "--rollouts", "2", "--iterations", "2"]
        .iter()
        .chain(extra)
        .map(|a| a.to_string())
        .collect();
    args.extend(["--out".to_string(), out.to_string()]);
    args
}

/// [`sef`] of owned arguments.
fn sef_of(args: &[String]) -> std::process::Output {
    sef(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// [`ok`] of owned arguments.
fn ok_of(args: &[String]) {
    ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
}

fn owned(args: &[&str]) -> Vec<String> {
    args.iter().map(|a| a.to_string()).collect()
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
        ("a training run", fresh(&map, &[], "{out}")),
        ("a training run", fresh(&map, &["--force"], "{out}")),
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
        // Pictures alone may be anybody's: unrecorded, they are files sef did not write.
        match folder {
            "foreign" | "run/checkpoint" => {}
            "pictures" => cases.push((folder, "files sef did not write", true)),
            _ => cases.push((folder, what, true)),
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
fn nothing_new_goes_inside_a_folder_sef_wrote() {
    let f = fixtures();
    let kinds = f.root.path().join("kinds");
    let mut tried = 0;
    for (_, args) in commands(&f) {
        if args.contains(&"--resume".to_string()) {
            continue;
        }
        // A new folder, and the run's own slots (a checkpoint the run has not saved yet, the
        // previous one its next save replaces), also through a link and `..`.
        for inside in [
            "run/new",
            "run/checkpoint.prev",
            "experiment/new",
            "experiment/z-e2-s9",
            "experiment/z-e2-s1/new",
            "report/new",
            "export/new",
            "pictures/new",
            "run/checkpoint/new",
            "run/checkpoint/nets",
            "link/new",
            "foreign/../run/new",
        ] {
            let case = f.root.path().join("case");
            if case.exists() {
                std::fs::remove_dir_all(&case).unwrap();
            }
            copy_dir(&kinds, &case);
            std::os::unix::fs::symlink(case.join("experiment"), case.join("link")).unwrap();
            let before = snapshot(&case);
            let (succeeded, output) = run_into(&args, &case.join(inside));
            tried += 1;
            assert!(!succeeded, "{output}");
            assert!(output.contains("is inside"), "{output}");
            assert_unchanged(&case, &before, &output);
        }
    }
    assert_eq!(tried, 8 * 12);
}

#[test]
fn a_folder_is_the_same_folder_by_any_name() {
    let f = fixtures();
    let kinds = f.root.path().join("kinds");
    let s = |p: &Path| p.display().to_string();
    let map = f.map.clone();
    // --force through a trailing slash, `.` and a link moves the run itself aside.
    for (name, out) in [("slash", "slash/"), ("dot", "dot/."), ("target", "link")] {
        copy_dir(&kinds.join("run"), &kinds.join(name));
        if name == "target" {
            std::os::unix::fs::symlink(kinds.join(name), kinds.join("link")).unwrap();
        }
        let out = s(&kinds.join(out));
        ok_of(&fresh(&map, &["--force"], &out));
        assert!(kinds.join(format!("{name}.old-1")).join("run.toml").is_file(), "{name}");
    }
    assert!(
        kinds.join("link").is_symlink(),
        "the link stays, its target was replaced"
    );
    // An export through a link replaces the export it points to.
    std::os::unix::fs::symlink(kinds.join("export"), kinds.join("export-link")).unwrap();
    ok(&[
        "export",
        "--checkpoint",
        &s(&kinds.join("slash")),
        "--out",
        &s(&kinds.join("export-link")),
    ]);
    assert!(kinds.join("export-link").is_symlink());
    assert_eq!(
        std::fs::read(kinds.join("export/run.toml")).unwrap(),
        std::fs::read(kinds.join("slash/run.toml")).unwrap()
    );
}

#[test]
fn a_users_folder_is_never_taken_for_sefs() {
    let f = fixtures();
    let root = f.root.path();
    let s = |p: &Path| p.display().to_string();
    let map = f.map.clone();
    let run = s(&f.run);
    // Files with the names sef writes, not written by sef.
    for (folder, file) in [
        ("notes", "report.md"),
        ("drawings", "map.png"),
        ("project", "config.toml"),
        ("cache", ".tmp-cache"),
        ("locks", ".sef.mine"),
    ] {
        let dir = root.join(folder);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(file), "mine\n").unwrap();
        let before = snapshot(&dir);
        for args in [
            fresh(&map, &[], &s(&dir)),
            fresh(&map, &["--force"], &s(&dir)),
            owned(&["report", &run, "--out", &s(&dir)]),
            owned(&["map", "show", &map, "--out", &s(&dir)]),
            owned(&["export", "--checkpoint", &run, "--out", &s(&dir)]),
        ] {
            let o = sef_of(&args);
            assert!(!o.status.success(), "{folder}: {}", text(&o));
            assert!(text(&o).contains("holds files sef did not write"), "{}", text(&o));
            assert_unchanged(&dir, &before, &text(&o));
        }
    }
    // Another tool's file of a name sef uses, in a folder around: no sef folder.
    std::fs::create_dir_all(root.join("tool")).unwrap();
    std::fs::write(root.join("tool/meta.json"), "{}").unwrap();
    std::fs::write(root.join("tool/run.toml"), "").unwrap();
    ok_of(&fresh(&map, &[], &s(&root.join("tool/run"))));
    // A report into a folder it reports on, which holds a report.md of the user's.
    copy_dir(&f.run, &root.join("notes/r1"));
    let o = sef(&["report", &s(&root.join("notes"))]);
    assert!(!o.status.success() && text(&o).contains("`report.md`"), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(root.join("notes/report.md")).unwrap(), "mine\n");
    // ... or is of another kind.
    copy_dir(&f.run, &root.join("kinds/pictures/r1"));
    let o = sef(&["report", &s(&root.join("kinds/pictures"))]);
    assert!(
        !o.status.success() && text(&o).contains("holds pictures"),
        "{}",
        text(&o)
    );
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

#[test]
fn a_run_stopped_before_its_first_checkpoint_says_there_is_nothing_to_continue() {
    let f = fixtures();
    let run = f.root.path().join("stopped");
    copy_dir(&f.run, &run);
    // What a run killed before its first save leaves: its records and tables, its lock.
    std::fs::remove_dir_all(run.join("checkpoint")).unwrap();
    std::fs::remove_dir_all(run.join("checkpoint.prev")).ok();
    std::fs::write(run.join(".sef.lock"), "999999").unwrap();
    let before = snapshot(&run);
    let s = run.display().to_string();
    let o = sef_of(&fresh(&f.map, &[], &s));
    assert!(
        !o.status.success() && text(&o).contains("stopped before its first checkpoint"),
        "{}",
        text(&o)
    );
    let o = sef(&["train", "--quiet", "--resume", &s]);
    assert!(
        !o.status.success() && text(&o).contains("there is nothing to continue"),
        "{}",
        text(&o)
    );
    assert!(text(&o).contains("--force"), "{}", text(&o));
    assert_unchanged(&run, &before, &text(&o));
    ok_of(&fresh(&f.map, &["--force"], &s));
    assert!(run.join("checkpoint/meta.json").is_file());
}

#[test]
fn links_plain_folders_and_damaged_checkpoints_at_the_edges() {
    let f = fixtures();
    let root = f.root.path();
    let kinds = root.join("kinds");
    let s = |p: &Path| p.display().to_string();
    let map = f.map.clone();
    let exp = s(&f.experiment);
    // An experiment's cell that is a link (to another experiment's cell) is refused, and the
    // other experiment is left as it was.
    let other = root.join("other");
    copy_dir(&kinds.join("experiment"), &other);
    let linked = root.join("linked");
    std::fs::create_dir(&linked).unwrap();
    std::fs::copy(other.join(".sef-folder"), linked.join(".sef-folder")).unwrap();
    std::os::unix::fs::symlink(other.join("z-e2-s1"), linked.join("z-e2-s1")).unwrap();
    let before = snapshot(&other);
    let o = sef(&["experiment", "--quiet", &exp, "--out", &s(&linked)]);
    assert!(!o.status.success() && text(&o).contains("is a link"), "{}", text(&o));
    assert_unchanged(&other, &before, &text(&o));
    // A link to nowhere as --out: said so.
    std::os::unix::fs::symlink(root.join("nowhere"), root.join("dangling")).unwrap();
    let o = sef(&["map", "show", &map, "--out", &s(&root.join("dangling"))]);
    assert!(
        !o.status.success() && text(&o).contains("which does not exist"),
        "{}",
        text(&o)
    );
    // A report into a plain folder of runs with files of its own, or one inside a report.
    let plain = root.join("plain");
    copy_dir(&f.run, &plain.join("r1"));
    std::fs::write(plain.join("returns_mine.png"), "mine").unwrap();
    let before = snapshot(&plain);
    let o = sef(&["report", &s(&plain)]);
    assert!(
        !o.status.success() && text(&o).contains("`returns_mine.png`"),
        "{}",
        text(&o)
    );
    assert_unchanged(&plain, &before, &text(&o));
    copy_dir(&f.run, &kinds.join("report/sub/r1"));
    let o = sef(&["report", &s(&kinds.join("report/sub"))]);
    assert!(!o.status.success() && text(&o).contains("is inside"), "{}", text(&o));
    // A run record beside files of the user's: a fresh run does not overwrite them.
    let claimed = root.join("claimed");
    std::fs::create_dir(&claimed).unwrap();
    std::fs::copy(kinds.join("run/.sef-folder"), claimed.join(".sef-folder")).unwrap();
    std::fs::write(claimed.join("config.toml"), "mine").unwrap();
    let o = sef_of(&fresh(&map, &[], &s(&claimed)));
    assert!(!o.status.success(), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(claimed.join("config.toml")).unwrap(), "mine");
    // A `checkpoint` that is a file, or a link to nowhere, is damage: the previous one is not
    // taken in its place, and a resume does not destroy it.
    for (name, damage) in [("file", 0), ("link", 1)] {
        let run = root.join(format!("damaged-{name}"));
        copy_dir(&f.run, &run);
        std::fs::remove_dir_all(run.join("checkpoint")).unwrap();
        if damage == 0 {
            std::fs::write(run.join("checkpoint"), "x").unwrap();
        } else {
            std::os::unix::fs::symlink(root.join("nowhere"), run.join("checkpoint")).unwrap();
        }
        let before = snapshot(&run);
        for args in [
            vec!["eval", "--checkpoint", &*s(&run)],
            vec!["train", "--quiet", "--resume", &*s(&run)],
        ] {
            let o = sef(&args);
            assert!(
                !o.status.success() && text(&o).contains("checkpoint: holds no meta.json"),
                "{}",
                text(&o)
            );
        }
        assert_unchanged(&run, &before, name);
    }
    // A checkpoint named through a link is refused naming its run's folder.
    std::os::unix::fs::symlink(kinds.join("run/checkpoint"), root.join("ckpt")).unwrap();
    let o = sef(&["map", "show", &map, "--out", &s(&root.join("ckpt"))]);
    assert!(
        text(&o).contains(&format!("({})", s(&kinds.join("run")))),
        "{}",
        text(&o)
    );
}

#[test]
fn a_lock_removes_a_dead_process_temporaries_only() {
    let dir = tempfile::tempdir().unwrap();
    let mut live = std::process::Command::new("sleep").arg("30").spawn().unwrap();
    let theirs = dir.path().join(format!(".tmp-{}-0-curves.png", live.id()));
    std::fs::write(&theirs, "being written").unwrap();
    let mine = dir.path().join(".tmp-notes");
    std::fs::write(&mine, "a user's").unwrap();
    drop(sef::files::lock_folder(dir.path()).unwrap());
    assert!(
        theirs.exists() && mine.exists(),
        "a live process's temporary, or a user's file, removed"
    );
    live.kill().unwrap();
    live.wait().unwrap();
    drop(sef::files::lock_folder(dir.path()).unwrap());
    assert!(!theirs.exists(), "a dead process's temporary stays");
    assert!(mine.exists());
}
