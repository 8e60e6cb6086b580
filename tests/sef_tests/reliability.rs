//! Reliability: runs killed at any moment resume exactly, Ctrl-C stops cleanly, and every bad
//! input gets a clear message and a non-zero exit, never a panic.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::common::{
    copy_dir, holds_entry, output_text as text, repo, sef_command, wait_for_sigint_handler, wait_until, weights,
};

/// A small config that trains in a few seconds and checkpoints often.
fn write_config(dir: &Path) -> std::path::PathBuf {
    let path = dir.join("small.toml");
    let map = repo("configs/maps/map1.toml");
    std::fs::write(
        &path,
        format!("map = {:?}\nmethod = \"z\"\nrollouts = 2\niterations = 400\nseed = 4\nhidden = [32]\ncheckpoint_every = 7\n", map),
    )
    .unwrap();
    path
}

fn train(config: &Path, out: &Path) -> Child {
    train_with(config, out, &[])
}

fn train_with(config: &Path, out: &Path, extra: &[&str]) -> Child {
    sef_command()
        .args([
            "train",
            "--quiet",
            "--config",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn resume(out: &Path) -> Child {
    sef_command()
        .args(["train", "--quiet", "--resume", out.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn sigkill_at_random_moments_then_resume_gives_the_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path());
    let straight = dir.path().join("straight");
    assert!(train(&config, &straight).wait().unwrap().success());

    let killed = dir.path().join("killed");
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut child = train(&config, &killed);
    let mut kills = 0;
    loop {
        // Let it run 30-300 ms, then SIGKILL it (unless it finished), and resume.
        let deadline = Instant::now() + Duration::from_millis(rng.random_range(30..300));
        while Instant::now() < deadline && child.try_wait().unwrap().is_none() {
            std::thread::sleep(Duration::from_millis(5));
        }
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
            assert!(status.success(), "the run failed after {kills} kills: {err}");
            break;
        }
        child.kill().unwrap();
        child.wait().unwrap();
        kills += 1;
        // Before the first checkpoint there is nothing to resume: start again (the folder
        // holds the killed run's config, so it takes --force).
        let resumable = sef::train::checkpoint::resolve(&killed).is_ok();
        child = if resumable {
            resume(&killed)
        } else {
            train_with(&config, &killed, &["--force"])
        };
    }
    assert!(kills >= 3, "only {kills} kills: the run was too quick to test");
    let a = std::fs::read_to_string(straight.join("curves.csv")).unwrap();
    let b = std::fs::read_to_string(killed.join("curves.csv")).unwrap();
    assert_eq!(a, b, "after {kills} kills");
    let (ra, rb) = (
        sef::train::checkpoint::load(&straight).unwrap(),
        sef::train::checkpoint::load(&killed).unwrap(),
    );
    assert_eq!(weights(&ra), weights(&rb));
}

#[test]
fn sigint_writes_a_checkpoint_and_exits_130() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path());
    let out = dir.path().join("run");
    let child = train(&config, &out);
    // Once it can catch the signal and its run has started (a fresh run writes its config
    // first), whichever iteration the signal lands in is the last.
    wait_for_sigint_handler(child.id());
    wait_until("the run's first file", || out.join("config.toml").is_file());
    let pid = child.id().to_string();
    assert!(Command::new("kill").args(["-INT", &pid]).status().unwrap().success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", text(&o));
    let msg = text(&o);
    assert!(
        msg.contains("interrupted: checkpoint written at iteration") && msg.contains("--resume"),
        "{msg}"
    );
    let it = sef::train::checkpoint::load(&out).unwrap().iteration;
    assert!(it > 0 && it < 400, "{it}");
}

/// (arguments, expected exit code, text the message must contain). `{dir}` is a scratch
/// folder with the files written below.
fn bad_inputs() -> Vec<(Vec<&'static str>, i32, &'static str)> {
    vec![
        // maps
        (
            vec!["map", "check", "{dir}/ragged.toml"],
            1,
            "ragged.toml: grid row 2: expected 5 characters like row 0, found 4",
        ),
        (
            vec!["map", "check", "{dir}/nogoal.toml"],
            1,
            "nogoal.toml: grid: no goals",
        ),
        (vec!["map", "check", "{dir}/unreachable.toml"], 1, "cannot be reached"),
        (
            vec!["map", "check", "{dir}/syntax.toml"],
            1,
            "syntax.toml: line 3, column 1: not a valid map file: invalid array",
        ),
        (
            vec!["map", "check", "{dir}/missing.toml"],
            1,
            "missing.toml: No such file",
        ),
        (
            vec!["map", "check", "{dir}/mapkey.toml"],
            1,
            "unknown key `grd`; did you mean `grid`?",
        ),
        // training configs
        (
            vec!["train", "--config", "{dir}/typo.toml"],
            1,
            "typo.toml: line 1, column 1: bad config: unknown key `rollout`; did you mean `rollouts`?",
        ),
        (
            vec!["train", "--config", "{dir}/neglr.toml"],
            1,
            "config field `lr_policy`: expected a positive learning rate, got -0.1",
        ),
        (
            vec!["train", "--config", "{dir}/zc.toml"],
            1,
            "config field `z_c`: expected a confidence bound in [0, 1), got 1",
        ),
        (
            vec!["train", "--seed", "9223372036854775808", "--iterations", "1"],
            1,
            "config field `seed`: expected at most 9223372036854775807 (what a TOML integer holds), got 9223372036854775808",
        ),
        (
            vec!["train", "--iterations", "18446744073709551615"],
            1,
            "config field `iterations`: expected 1..=9223372036854775807, got 18446744073709551615",
        ),
        (
            vec!["train", "--config", "{dir}/huge.toml"],
            1,
            "config field `hidden`: on map map1 the networks of hidden widths [100000, 100000] need about",
        ),
        (
            vec!["train", "--config", "{dir}/long.toml"],
            1,
            "config fields `max_steps` and `rollouts`: on map",
        ),
        (
            vec!["map", "check", "{dir}/bigmap.toml"],
            1,
            "bigmap.toml: larger than 16 MiB: not a sef input file",
        ),
        (
            vec!["--threads", "0", "train"],
            2,
            "invalid value '0' for '--threads <THREADS>': must be at least 1",
        ),
        (
            vec!["experiment", "--jobs", "0"],
            2,
            "invalid value '0' for '--jobs <JOBS>': must be at least 1",
        ),
        (
            vec!["eval", "--checkpoint", "{dir}/good", "--episodes", "0"],
            2,
            "invalid value '0' for '--episodes <EPISODES>': must be at least 1",
        ),
        (
            vec!["experiment", "{dir}/exp-dup.toml", "--out", "{dir}/dup-out"],
            1,
            "exp-dup.toml: field `seeds`: expected no value twice, got [1, 1]",
        ),
        (
            vec!["experiment", "{dir}/exp-nomap.toml", "--out", "{dir}/nomap-out"],
            1,
            "nope.toml",
        ),
        (
            vec!["report", "{dir}/rep-missing"],
            1,
            "curves.csv: line 3: iteration 2, task 0 where iteration 1, task 1 should come (2 tasks, one row each per iteration)",
        ),
        (vec!["report", "{dir}/rep-empty"], 1, "curves.csv: no iterations"),
        (
            vec!["report", "{dir}/rep-mixed"],
            1,
            "runs of different maps cannot share a report; report them apart: map map2 (hash 964d681f6f7461cc): 1 runs",
        ),
        (
            vec!["train", "--resume", "{dir}/cutcurves"],
            1,
            "bytes with fingerprint",
        ),
        (
            vec!["map", "check", "{dir}/emptygroup.toml"],
            1,
            "emptygroup.toml: sharing.a: an empty group []; every group holds at least one task",
        ),
        (
            vec!["map", "check", "{dir}/unusedletter.toml"],
            1,
            "unusedletter.toml: sharing.b: region letter 'b' is on no cell of the regions grid",
        ),
        (vec!["map", "check", "{dir}/badtable.toml"], 1, "badstarts.txt"),
        (
            vec!["experiment", "{dir}/exp-notable.toml", "--out", "{dir}/notable-out"],
            1,
            "badstarts.txt",
        ),
        (
            vec!["train", "--config", "{dir}/steps.toml"],
            1,
            "config field `max_steps`: expected 1..=100000 actions per episode, got 0",
        ),
        (
            vec!["train", "--config", "{dir}/reward.toml"],
            1,
            "config field `goal_reward`: expected a finite reward, got inf",
        ),
        (
            vec!["train", "--config", "{dir}/type.toml"],
            1,
            "type.toml: line 1, column 12: bad config: invalid type",
        ),
        (
            vec!["train", "--rollouts", "0", "--iterations", "1"],
            1,
            "config field `rollouts`: expected 1..=256",
        ),
        (
            vec!["train", "--iterations", "0"],
            1,
            "config field `iterations`: expected 1..=9223372036854775807, got 0",
        ),
        (
            vec!["train", "--config", "{dir}/badmethod.toml"],
            1,
            "unknown variant `sarsa`",
        ),
        (
            vec!["train", "--config", "{dir}/oracle4.toml"],
            1,
            "config field `oracle`: map map4_nowall has no regions",
        ),
        (
            vec!["train", "--config", "{dir}/table.toml"],
            1,
            "config field `rollouts`: the start table has 24 starts per iteration, fewer than rollouts = 30",
        ),
        (
            vec!["train", "--map", "{dir}/missing.toml", "--iterations", "1"],
            1,
            "missing.toml: No such file",
        ),
        (
            vec![
                "train",
                "--iterations",
                "1",
                "--rollouts",
                "1",
                "--out",
                "/proc/sef-cannot-write",
            ],
            1,
            "/proc/sef-cannot-write",
        ),
        // experiments
        (
            vec!["experiment", "{dir}/exp-empty.toml"],
            1,
            "field `methods`: expected at least one method",
        ),
        (
            vec!["experiment", "{dir}/exp-seed.toml"],
            1,
            "[train].seed: set by the experiment's grid",
        ),
        (
            vec!["experiment", "{dir}/exp-key.toml"],
            1,
            "unknown key `iteration`; did you mean `iterations`?",
        ),
        // checkpoints
        (
            vec!["eval", "--checkpoint", "{dir}"],
            1,
            "not a checkpoint: no meta.json",
        ),
        (
            vec!["eval", "--checkpoint", "{dir}/corrupt"],
            1,
            "corrupt checkpoint metadata",
        ),
        (
            vec!["eval", "--checkpoint", "{dir}/newer"],
            1,
            "checkpoint format 99 is newer than this sef understands",
        ),
        (
            vec!["eval", "--checkpoint", "{dir}/truncated"],
            1,
            "truncated/checkpoint/nets/policy_0.bpk: ",
        ),
        (
            vec!["eval", "--checkpoint", "{dir}/othermap"],
            1,
            "othermap/checkpoint/map.toml: ",
        ),
        // flags
        (
            vec!["train", "--method", "sarsa"],
            2,
            "invalid value 'sarsa' for '--method",
        ),
        (
            vec!["train", "--rollouts", "many"],
            2,
            "invalid value 'many' for '--rollouts",
        ),
        (vec!["experiment", "--shard", "3/2"], 2, "expected I/N with 0 <= I < N"),
        (
            vec!["train", "--backend", "cuda", "--iterations", "1"],
            1,
            "cuda is not compiled into this binary; rebuild with `cargo build --release --features cuda`",
        ),
        (vec!["eval"], 2, "--checkpoint <CHECKPOINT>"),
        (vec!["report", "{dir}/empty"], 1, "no runs found"),
    ]
}

#[test]
fn bad_inputs_get_clear_messages_and_exit_codes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let map1 = repo("configs/maps/map1.toml");
    let map4 = repo("configs/maps/map4_nowall.toml");
    let w = |name: &str, text: String| std::fs::write(d.join(name), text).unwrap();
    w(
        "ragged.toml",
        "name = \"r\"\ngrid = \"\"\"\n#####\n#0.1#\n####\n\"\"\"\n".into(),
    );
    w(
        "nogoal.toml",
        "name = \"n\"\ngrid = \"\"\"\n#####\n#...#\n#####\n\"\"\"\n".into(),
    );
    w(
        "unreachable.toml",
        "name = \"u\"\ngrid = \"\"\"\n#####\n#0#1#\n#####\n\"\"\"\n".into(),
    );
    w("syntax.toml", "name = \"s\"\ngrid = [\n".into());
    w(
        "mapkey.toml",
        "name = \"k\"\ngrd = \"\"\"\n###\n#0#\n###\n\"\"\"\n".into(),
    );
    w("typo.toml", "rollout = 8\n".into());
    w("neglr.toml", "lr_policy = -0.1\n".into());
    w("zc.toml", "z_c = 1.0\n".into());
    w("type.toml", "rollouts = \"eight\"\n".into());
    w("steps.toml", "max_steps = 0\n".into());
    w("huge.toml", "hidden = [100000, 100000]\n".into());
    // Every task's 256 episodes of up to 100,000 steps on a house with 10 tasks: tens of GB
    // of episodes, refused before any is run.
    w("house.toml", sef::env::house(60, 10).unwrap());
    w(
        "long.toml",
        format!(
            "map = {:?}\nmethod = \"z\"\nrollouts = 256\nmax_steps = 100000\n",
            dir.path().join("house.toml")
        ),
    );
    w("bigmap.toml", " ".repeat(17 << 20));
    let two_tasks =
        "name = \"r\"\ngrid = \"\"\"\n#####\n#0.1#\n#####\n\"\"\"\nregions = \"\"\"\n#####\n#aaa#\n#####\n\"\"\"\n";
    w("emptygroup.toml", format!("{two_tasks}[sharing]\na = [[0, 1], []]\n"));
    w(
        "unusedletter.toml",
        format!("{two_tasks}[sharing]\na = [[0, 1]]\nb = [[0], [1]]\n"),
    );
    w("badstarts.txt", "9,9\n".into());
    w(
        "badtable.toml",
        format!("{two_tasks}start_table = \"badstarts.txt\"\n[sharing]\na = [[0, 1]]\n"),
    );
    w("reward.toml", "goal_reward = inf\n".into());
    w("badmethod.toml", "method = \"sarsa\"\n".into());
    w(
        "oracle4.toml",
        format!("map = {map4:?}\nmethod = \"oracle\"\noracle = \"regions\"\niterations = 1\n"),
    );
    w(
        "table.toml",
        format!("map = {map1:?}\nstarts = \"table\"\nrollouts = 30\niterations = 1\n"),
    );
    let exp = |extra: &str| {
        format!("name = \"e\"\nmap = {map1:?}\nmethods = [\"z\"]\nrollouts = [2]\nseeds = [1]\niterations = 2\n{extra}")
    };
    w("exp-empty.toml", exp("").replace("methods = [\"z\"]", "methods = []"));
    w("exp-seed.toml", exp("[train]\nseed = 3\n"));
    w("exp-key.toml", exp("").replace("iterations = 2", "iteration = 2"));
    w("exp-dup.toml", exp("").replace("seeds = [1]", "seeds = [1, 1]"));
    w("exp-nomap.toml", exp("").replace("map1.toml", "nope.toml"));
    w(
        "exp-notable.toml",
        exp("[train]\nstarts = \"table\"\n").replace(&format!("{map1:?}"), &format!("{:?}", d.join("badtable.toml"))),
    );
    std::fs::create_dir_all(d.join("empty")).unwrap();
    // Checkpoints: a real one, then damaged copies.
    let good = d.join("good");
    let cfg = sef::TrainConfig {
        map: map1.clone(),
        rollouts: 2,
        iterations: 2,
        hidden: vec![8],
        ..Default::default()
    };
    sef::Run::new(cfg)
        .unwrap()
        .train(&good, &sef::Stop::new(), &mut |_, _| {})
        .unwrap();
    let copy = |name: &str| {
        let to = d.join(name).join("checkpoint");
        std::fs::create_dir_all(to.join("nets")).unwrap();
        std::fs::create_dir_all(to.join("optim")).unwrap();
        for sub in ["", "nets", "optim"] {
            for e in std::fs::read_dir(good.join("checkpoint").join(sub)).unwrap() {
                let p = e.unwrap().path();
                if p.is_file() {
                    std::fs::copy(&p, to.join(sub).join(p.file_name().unwrap())).unwrap();
                }
            }
        }
        to
    };
    std::fs::write(copy("corrupt").join("meta.json"), "{ \"format_version\": 1, ").unwrap();
    let newer = copy("newer").join("meta.json");
    let meta = std::fs::read_to_string(&newer).unwrap().replace(
        &format!("\"format_version\": {}", sef::train::checkpoint::FORMAT_VERSION),
        "\"format_version\": 99",
    );
    std::fs::write(&newer, meta).unwrap();
    let net = copy("truncated").join("nets/policy_0.bpk");
    let bytes = std::fs::read(&net).unwrap();
    std::fs::write(&net, &bytes[..bytes.len() / 3]).unwrap();
    let other = copy("othermap").join("map.toml");
    std::fs::write(
        &other,
        std::fs::read_to_string(repo("configs/maps/map1_v323.toml")).unwrap(),
    )
    .unwrap();

    // Report inputs: a run with one task's rows gone, one with a header only, and a folder
    // with runs of two maps.
    let run_with = |name: &str, curves: &str, config: &str| {
        let to = d.join(name);
        std::fs::create_dir_all(&to).unwrap();
        std::fs::write(to.join("curves.csv"), curves).unwrap();
        std::fs::write(to.join("config.toml"), config).unwrap();
        let run = sef::Run::new(sef::TrainConfig::parse(config, name).unwrap()).unwrap();
        std::fs::write(to.join("run.toml"), run.record().to_toml()).unwrap();
    };
    let good_curves = std::fs::read_to_string(good.join("curves.csv")).unwrap();
    let good_config = std::fs::read_to_string(good.join("config.toml")).unwrap();
    let mut lines: Vec<&str> = good_curves.lines().collect();
    lines.remove(2); // iteration 1, task 1
    run_with("rep-missing/r", &(lines.join("\n") + "\n"), &good_config);
    run_with(
        "rep-empty/r",
        &(good_curves.lines().next().unwrap().to_string() + "\n"),
        &good_config,
    );
    run_with("rep-mixed/a", &good_curves, &good_config);
    let map2 = repo("configs/maps/map2.toml");
    let other_config = good_config
        .lines()
        .map(|l| {
            if l.starts_with("map = ") {
                format!("map = {map2:?}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    run_with("rep-mixed/b", &good_curves, &other_config);
    // A checkpoint whose curves lost their last rows.
    let cut = copy("cutcurves").join("curves.csv");
    let curves = std::fs::read_to_string(&cut).unwrap();
    std::fs::write(&cut, &curves[..curves.len() - 40]).unwrap();

    let cases = bad_inputs();
    assert!(cases.len() >= 25);
    for (args, code, expected) in cases {
        let args: Vec<String> = args.iter().map(|a| a.replace("{dir}", d.to_str().unwrap())).collect();
        let o = sef_command().args(&args).output().unwrap();
        let t = text(&o);
        assert_eq!(o.status.code(), Some(code), "sef {args:?}: {t}");
        assert!(t.contains(expected), "sef {args:?}: expected {expected:?} in {t:?}");
        assert!(!t.contains("panicked"), "sef {args:?} panicked: {t}");
    }
}

#[test]
fn a_numerical_fault_names_the_network_and_iteration_and_keeps_the_last_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    // A learning rate of 1e30 blows the policies up within a few steps.
    let cfg = sef::TrainConfig {
        map: repo("configs/maps/map1.toml"),
        method: sef::Method::Independent,
        rollouts: 2,
        iterations: 50,
        hidden: vec![16],
        lr_policy: 1e30,
        checkpoint_every: 1,
        ..Default::default()
    };
    let mut run = sef::Run::new(cfg).unwrap();
    let err = run
        .train(dir.path(), &sef::Stop::new(), &mut |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(err.starts_with("numerical fault: iteration "), "{err}");
    assert!(
        err.contains("network policy_") || err.contains("network value_"),
        "{err}"
    );
    // The last checkpoint is from before the fault and loads.
    let last = sef::train::checkpoint::load(dir.path()).unwrap();
    assert!(last.iteration >= 1 && last.iteration < 50, "{}", last.iteration);
}

/// Waits until `pid` holds the lock of `dir` (its lock file names it).
fn wait_for_lock(dir: &Path, pid: u32) {
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::fs::read_to_string(dir.join(".sef.lock")).ok().as_deref() != Some(pid.to_string().as_str()) {
        assert!(Instant::now() < deadline, "no lock taken on {}", dir.display());
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn a_second_process_on_a_run_folder_refuses_at_once_and_the_first_ends_as_alone() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path());
    let straight = dir.path().join("straight");
    assert!(train(&config, &straight).wait().unwrap().success());
    let out = dir.path().join("run");
    let first = train(&config, &out);
    wait_for_lock(&out, first.id());
    // A second fresh run, a resume and an experiment's report all meet the lock.
    let t = Instant::now();
    let second = train(&config, &out).wait_with_output().unwrap();
    assert_eq!(second.status.code(), Some(1), "{}", text(&second));
    let msg = text(&second);
    assert!(
        msg.contains(&format!("in use by another sef process (PID {})", first.id())) && !msg.contains("panicked"),
        "{msg}"
    );
    let again = resume(&out).wait_with_output().unwrap();
    assert_eq!(again.status.code(), Some(1), "{}", text(&again));
    assert!(t.elapsed() < Duration::from_secs(10), "the refusals waited");
    let o = first.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let a = std::fs::read_to_string(straight.join("curves.csv")).unwrap();
    let b = std::fs::read_to_string(out.join("curves.csv")).unwrap();
    assert_eq!(a, b, "the first run ends as it would alone");
    // A SIGKILLed holder leaves no stale lock: the next process gets its folder at once.
    let other = dir.path().join("other");
    let mut killed = train(&config, &other);
    wait_for_lock(&other, killed.id());
    killed.kill().unwrap();
    killed.wait().unwrap();
    let after = train_with(&config, &other, &["--force", "--iterations", "3"])
        .wait_with_output()
        .unwrap();
    assert!(after.status.success(), "{}", text(&after));
}

#[test]
fn a_fresh_run_never_overwrites_a_run_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path());
    let out = dir.path().join("run");
    let short = ["--iterations", "3"];
    assert!(train_with(&config, &out, &short).wait().unwrap().success());
    let before = std::fs::read_to_string(out.join("curves.csv")).unwrap();
    let o = train_with(&config, &out, &["--iterations", "5"])
        .wait_with_output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let d = out.display();
    assert!(
        text(&o).contains(&format!(
            "holds a run already; continue it with `sef train --resume {d}`, or add --force"
        )),
        "{}",
        text(&o)
    );
    assert_eq!(
        std::fs::read_to_string(out.join("curves.csv")).unwrap(),
        before,
        "untouched"
    );
    // --force moves the old run aside, whole, and starts afresh.
    let o = train_with(&config, &out, &["--iterations", "5", "--force"])
        .wait_with_output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let aside = dir.path().join("run.old-1");
    assert_eq!(std::fs::read_to_string(aside.join("curves.csv")).unwrap(), before);
    assert_eq!(sef::train::checkpoint::load(&aside).unwrap().iteration, 3);
    assert_eq!(sef::train::checkpoint::load(&out).unwrap().iteration, 5);
}

#[test]
fn a_refused_config_leaves_no_output_folder() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = sef_command()
        .args(["train", "--seed", "9223372036854775808", "--iterations", "1", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(!out.exists(), "an output folder was made for a refused run");
    let exp = dir.path().join("exp");
    let cfg = dir.path().join("e.toml");
    std::fs::write(
        &cfg,
        "name = \"e\"\nmap = \"nope.toml\"\nmethods = [\"z\"]\nrollouts = [2]\nseeds = [1]\niterations = 2\n",
    )
    .unwrap();
    let o = sef_command()
        .arg("experiment")
        .arg(&cfg)
        .arg("--out")
        .arg(&exp)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("nope.toml") && !exp.exists(), "{}", text(&o));
}

/// A small tmpfs mounted on a scratch folder for the life of the value; None, with the reason
/// printed, where this process is not root and so may not mount. As root a failed mount is a
/// failure of the test: it would otherwise pass having checked nothing.
struct SmallDisk {
    dir: tempfile::TempDir,
}

impl SmallDisk {
    fn mount(bytes: usize) -> Option<SmallDisk> {
        let uid = Command::new("id").arg("-u").output().unwrap();
        if String::from_utf8_lossy(&uid.stdout).trim() != "0" {
            eprintln!("skipped: not root, so this process cannot mount the small tmpfs the test fills");
            return None;
        }
        let dir = tempfile::tempdir().unwrap();
        let mounted = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={bytes}"), "tmpfs"])
            .arg(dir.path())
            .output()
            .unwrap();
        assert!(
            mounted.status.success(),
            "root could not mount a tmpfs on {}: {}",
            dir.path().display(),
            String::from_utf8_lossy(&mounted.stderr)
        );
        Some(SmallDisk { dir })
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }

    /// Fills the disk but for about `left` bytes.
    fn fill(&self, left: u64) {
        let stat = Command::new("df")
            .args(["--output=avail", "-B1"])
            .arg(self.path())
            .output()
            .unwrap();
        let avail: u64 = String::from_utf8_lossy(&stat.stdout)
            .lines()
            .nth(1)
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        let filler = vec![0u8; avail.saturating_sub(left) as usize];
        std::fs::write(self.path().join("filler"), filler).unwrap();
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.dir.path()).status();
    }
}

#[test]
fn a_full_disk_stops_the_run_with_the_path_and_keeps_the_last_checkpoint() {
    let Some(disk) = SmallDisk::mount(8 << 20) else {
        return;
    };
    let config = write_config(disk.path());
    let out = disk.path().join("run");
    let o = train_with(&config, &out, &["--iterations", "7"])
        .wait_with_output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    // Room for the config, not for the next checkpoint's networks.
    disk.fill(16 << 10);
    let o = sef_command()
        .args(["train", "--quiet", "--resume"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let msg = text(&o);
    assert!(
        msg.contains("No space left on device") && msg.contains(out.to_str().unwrap()) && !msg.contains("panicked"),
        "{msg}"
    );
    // The checkpoint before the fault is whole, and the run continues once there is room.
    assert_eq!(sef::train::checkpoint::load(&out).unwrap().iteration, 7);
    std::fs::remove_file(disk.path().join("filler")).unwrap();
    let o = sef_command()
        .args(["train", "--quiet", "--resume"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
}

#[test]
fn sigkill_during_an_experiment_and_its_report_then_rerun_completes_it() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("exp.toml");
    let map = repo("configs/maps/map1.toml");
    std::fs::write(
        &cfg,
        format!(
            "name = \"k\"\nmap = {map:?}\nmethods = [\"independent\", \"z\"]\nrollouts = [2]\nseeds = [1, 2]\niterations = 150\n[train]\nhidden = [16]\ncheckpoint_every = 10\n"
        ),
    )
    .unwrap();
    let experiment = |out: &Path| {
        sef_command()
            .args([
                "experiment",
                cfg.to_str().unwrap(),
                "--quiet",
                "--out",
                out.to_str().unwrap(),
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let straight = dir.path().join("straight");
    assert!(experiment(&straight).wait().unwrap().success());
    let killed = dir.path().join("killed");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut kills = 0;
    loop {
        let mut child = experiment(&killed);
        let deadline = Instant::now() + Duration::from_millis(rng.random_range(50..400));
        while Instant::now() < deadline && child.try_wait().unwrap().is_none() {
            std::thread::sleep(Duration::from_millis(5));
        }
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
            assert!(status.success(), "the experiment failed after {kills} kills: {err}");
            break;
        }
        child.kill().unwrap();
        child.wait().unwrap();
        kills += 1;
    }
    assert!(kills >= 2, "only {kills} kills: the experiment was too quick to test");
    for cell in ["independent-e2-s1", "independent-e2-s2", "z-e2-s1", "z-e2-s2"] {
        let a = std::fs::read_to_string(straight.join(cell).join("curves.csv")).unwrap();
        let b = std::fs::read_to_string(killed.join(cell).join("curves.csv")).unwrap();
        assert_eq!(a, b, "{cell} after {kills} kills");
    }
    // A report killed part way leaves what the next one completes.
    let mut report = sef_command()
        .args(["report", killed.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(30));
    let _ = report.kill();
    report.wait().unwrap();
    let o = sef_command()
        .args(["report", killed.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        std::fs::read_to_string(straight.join("summary.csv")).unwrap(),
        std::fs::read_to_string(killed.join("summary.csv")).unwrap()
    );
}

#[test]
fn parallel_parts_keep_their_order_and_pass_a_panic_on_without_hanging() {
    use sef::cpu::{join, on_busy_pool, par_map};
    use std::panic::{AssertUnwindSafe, catch_unwind};
    let pool = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap();
    pool.install(|| {
        on_busy_pool(|| {
            // Items of uneven cost come back in item order, nested parts included.
            let cost = |i: u64| (0..(i % 7) * 20_000).fold(i, |a, x| a ^ x.wrapping_mul(31));
            let want: Vec<u64> = (0..60).map(cost).collect();
            assert_eq!(par_map((0..60).collect(), cost), want);
            let (a, b) = join(|| par_map(vec![1, 2, 3], |x| x * 10), || par_map(vec![4], |x| x + 1));
            assert_eq!((a, b), (vec![10, 20, 30], vec![5]));
            // A job's panic reaches the caller once the other jobs are done.
            let failed = catch_unwind(AssertUnwindSafe(|| {
                par_map((0..20).collect(), |i: i32| if i == 13 { panic!("job 13") } else { i })
            }));
            assert!(failed.is_err());
            let failed = catch_unwind(AssertUnwindSafe(|| join(|| 1, || panic!("b"))));
            assert!(failed.is_err());
        })
    });
    // A panic of the run itself ends the polling threads too.
    let failed = catch_unwind(AssertUnwindSafe(|| pool.install(|| on_busy_pool(|| panic!("the run")))));
    assert!(failed.is_err());
    assert_eq!(pool.install(|| on_busy_pool(|| 42)), 42);
}

#[test]
fn ctrl_c_stops_a_report_at_once_leaving_only_complete_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    // The committed environment 2 study: 120 runs, a few seconds of reading and drawing.
    let child = sef_command()
        .args([
            "report",
            "artifacts/reference/env2-five-rooms",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Once the report is drawing into its staging folder.
    wait_for_sigint_handler(child.id());
    wait_until("the report's staging folder", || holds_entry(&out, ".tmp-"));
    let sent = Instant::now();
    assert!(
        Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .unwrap()
            .success()
    );
    let o = child.wait_with_output().unwrap();
    // Between two figures: well before the report would have ended (about 5 s here).
    assert!(sent.elapsed() < Duration::from_secs(3), "took {:?}", sent.elapsed());
    assert_eq!(o.status.code(), Some(130), "{}", String::from_utf8_lossy(&o.stderr));
    // The report is staged: nothing of it lands until it is done, and the staging goes.
    assert!(!out.join("summary.csv").exists() && !out.join("report.md").exists());
    // Whatever was written is whole: no temporaries, every PNG ends with its IEND chunk.
    for e in std::fs::read_dir(&out).into_iter().flatten() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        assert!(!name.starts_with('.'), "{name} left behind");
        if name.ends_with(".png") {
            let bytes = std::fs::read(&p).unwrap();
            assert!(
                bytes.len() > 12 && &bytes[bytes.len() - 8..bytes.len() - 4] == b"IEND",
                "{name}"
            );
        }
    }
}

/// An open square map of `side` × `side` free cells (walls around: `side` + 2 a side) with one
/// goal in the top-left corner.
fn open_map(side: usize) -> String {
    let wall = "#".repeat(side + 2);
    let mut rows = vec![wall.clone()];
    for y in 0..side {
        let inner = if y == 0 {
            format!("0{}", ".".repeat(side - 1))
        } else {
            ".".repeat(side)
        };
        rows.push(format!("#{inner}#"));
    }
    rows.push(wall);
    format!("name = \"open{side}\"\ngrid = \"\"\"\n{}\n\"\"\"\n", rows.join("\n"))
}

#[test]
fn maps_at_the_edges_get_exact_figures_or_a_refusal_with_their_size() {
    // 2000 × 2000 cells: the distances (king moves: Chebyshev to the corner) sum to about
    // 5.3e9, past what 32 bits hold; the mean is Σ k (2k + 1) / n² exactly.
    let n = 2000u64;
    let map = sef::env::Map::parse(&open_map(n as usize), "open.toml").unwrap();
    let field = sef::env::DistanceField::new(&map, 0);
    let exact = (0..n).map(|k| k * (2 * k + 1)).sum::<u64>() as f64 / (n * n) as f64;
    assert!((field.mean() - exact).abs() < 1e-6, "{} against {exact}", field.mean());

    // Too large to draw: refused with the size, before any folder is made.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("big.toml");
    std::fs::write(&file, open_map(399)).unwrap();
    let out = dir.path().join("pictures");
    let o = sef_command()
        .args(["map", "show", file.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains("401 × 401 = 160801 cells is more than the 160000"),
        "{}",
        text(&o)
    );
    assert!(!out.exists() && !text(&o).contains("panicked"));
    // 400 × 400 (walls included) is drawn.
    std::fs::write(&file, open_map(398)).unwrap();
    let o = sef_command()
        .args(["map", "show", file.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(out.join("map.png").is_file());
}

#[test]
fn messages_a_user_pastes_are_shell_words_and_a_file_is_named_as_one() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path());
    // A folder whose name holds a space and a quote: the hint to resume it pastes as one word.
    let out = dir.path().join("my run's folder");
    let o = train_with(&config, &out, &["--iterations", "1"])
        .wait_with_output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let o = train_with(&config, &out, &["--iterations", "1"])
        .wait_with_output()
        .unwrap();
    let quoted = format!("'{}'", out.display().to_string().replace('\'', "'\\''"));
    assert!(
        text(&o).contains(&format!("sef train --resume {quoted}")),
        "{}",
        text(&o)
    );
    let pasted = Command::new("sh")
        .args(["-c", &format!("test -d {quoted}")])
        .status()
        .unwrap();
    assert!(pasted.success(), "the hint's path does not paste: {quoted}");
    // A relative name that starts with `-` pastes as a path, not an option.
    let in_dir = |args: &[&str]| sef_command().current_dir(dir.path()).args(args).output().unwrap();
    let fresh = [
        "train",
        "--quiet",
        "--config",
        config.to_str().unwrap(),
        "--iterations",
        "1",
        "--out=-run",
    ];
    let o = in_dir(&fresh);
    assert!(o.status.success(), "{}", text(&o));
    let o = in_dir(&fresh);
    assert!(text(&o).contains("sef train --resume ./-run`"), "{}", text(&o));
    // Resumed, a run says what this call trained.
    let o = in_dir(&["train", "--quiet", "--resume", "./-run", "--iterations", "3"]);
    assert!(
        text(&o).contains("for 2 iterations from iteration 1 to 3"),
        "{}",
        text(&o)
    );
    // --out naming a file: said so, not the system's "File exists".
    let file = dir.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    let o = train_with(&config, &file, &["--iterations", "1"])
        .wait_with_output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains("a-file is a file, where a folder is to be made"),
        "{}",
        text(&o)
    );
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "x");
}

#[test]
fn a_checkpoint_refuses_a_file_copied_in_from_another_run_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path());
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    for (out, seed) in [(&a, "4"), (&b, "5")] {
        let o = train_with(&config, out, &["--iterations", "2", "--seed", seed])
            .wait_with_output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o));
    }
    // Every file a checkpoint holds is recorded, so one of another run of the same shape
    // (another seed) is refused by eval and by resume, named, whichever file it is.
    for file in ["nets/policy_1.bpk", "optim/z_0_1.bpk", "curves.csv"] {
        let target = dir.path().join(format!("a-{}", file.replace('/', "-")));
        copy_dir(&a, &target);
        std::fs::copy(b.join("checkpoint").join(file), target.join("checkpoint").join(file)).unwrap();
        for args in [
            vec!["eval", "--checkpoint", target.to_str().unwrap()],
            vec!["train", "--quiet", "--resume", target.to_str().unwrap()],
        ] {
            let o = sef_command().args(&args).output().unwrap();
            assert_eq!(o.status.code(), Some(1), "{args:?}: {}", text(&o));
            assert!(
                text(&o).contains(&format!("{file}: ")) && text(&o).contains("another run's"),
                "{args:?}: {}",
                text(&o)
            );
        }
    }
    // Nor may a file be added, one it records be missing, or its record itself be edited
    // (the iteration, a generator's state, a file's stamp); and a checkpoint without its
    // record is damaged, not the crash between a save's renames: the one before it is not
    // taken in its place without a word.
    fn edit(t: &Path, from: &str, to: &str) {
        let meta = t.join("checkpoint/meta.json");
        let text = std::fs::read_to_string(&meta).unwrap();
        assert!(text.contains(from), "{from}");
        std::fs::write(&meta, text.replacen(from, to, 1)).unwrap();
    }
    type Damage<'a> = (&'a str, &'a str, Box<dyn Fn(&Path)>);
    let damages: Vec<Damage> = vec![
        (
            "added",
            "nets/value_9.bpk",
            Box::new(|t: &Path| {
                std::fs::copy(
                    t.join("checkpoint/nets/value_0.bpk"),
                    t.join("checkpoint/nets/value_9.bpk"),
                )
                .unwrap();
            }),
        ),
        (
            "notes",
            "notes.txt",
            Box::new(|t: &Path| std::fs::write(t.join("checkpoint/notes.txt"), "x").unwrap()),
        ),
        (
            "emptydir",
            "extra/",
            Box::new(|t: &Path| std::fs::create_dir(t.join("checkpoint/extra")).unwrap()),
        ),
        // A whole checkpoint of another run (seed 5) in this run's folder.
        (
            "swapped",
            "checkpoint",
            Box::new(|t: &Path| {
                let b = t.parent().unwrap().join("b");
                std::fs::remove_dir_all(t.join("checkpoint")).unwrap();
                copy_dir(&b.join("checkpoint"), &t.join("checkpoint"));
            }),
        ),
        (
            "iteration",
            "meta.json",
            Box::new(|t: &Path| edit(t, "\"iteration\": 2", "\"iteration\": 1")),
        ),
        (
            "stream",
            "meta.json",
            Box::new(|t: &Path| edit(t, "\"word_pos\": ", "\"word_pos\": 1")),
        ),
        (
            "gone",
            "curves.csv",
            Box::new(|t: &Path| std::fs::remove_file(t.join("checkpoint/curves.csv")).unwrap()),
        ),
        (
            "no-meta",
            "checkpoint",
            Box::new(|t: &Path| std::fs::remove_file(t.join("checkpoint/meta.json")).unwrap()),
        ),
    ];
    for (name, named, damage) in &damages {
        let target = dir.path().join(format!("a-{name}"));
        copy_dir(&a, &target);
        damage(&target);
        for args in [
            vec!["eval", "--checkpoint", target.to_str().unwrap()],
            vec!["train", "--quiet", "--resume", target.to_str().unwrap()],
        ] {
            let o = sef_command().args(&args).output().unwrap();
            assert_eq!(o.status.code(), Some(1), "{name} {args:?}: {}", text(&o));
            assert!(
                text(&o).contains(&format!("{named}: ")),
                "{name} {args:?}: {}",
                text(&o)
            );
        }
    }
    // The untouched checkpoint still loads.
    let o = sef_command()
        .args(["eval", "--checkpoint", a.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
}

#[test]
fn a_refused_resume_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    // A model export: refused, and no lock file left in it, so an export over it still works.
    let model = dir.path().join("model");
    copy_dir(&repo("models/env1-gated-z"), &model);
    let before: Vec<_> = std::fs::read_dir(&model)
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    let o = sef_command()
        .args(["train", "--quiet", "--resume", model.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains("holds a model export, not a training run"),
        "{}",
        text(&o)
    );
    let after: Vec<_> = std::fs::read_dir(&model)
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert_eq!(before, after);
    let o = sef_command()
        .args([
            "export",
            "--checkpoint",
            "models/env1-gated-z",
            "--out",
            model.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    // A folder that does not exist: refused, and not made.
    let missing = dir.path().join("nothing-here");
    let o = sef_command()
        .args(["train", "--quiet", "--resume", missing.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(!missing.exists(), "{}", text(&o));
}
