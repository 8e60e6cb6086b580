//! The shipped models (models/) are what their documented commands make with today's code:
//! the smallest is retrained by the command models/README.md gives for it, exported, and
//! compared with the committed folder file by file: the networks by their parameters (a
//! network file also holds Burn's parameter ids, drawn afresh in every process, and so
//! meta.json's fingerprints of them differ too), every other file byte for byte.

use std::collections::BTreeMap;
use std::path::Path;

use super::common::{repo, sef_command, weights};

/// The `sef train ...` command that models/README.md's table gives for `model`, as words.
fn documented_command(model: &str) -> Vec<String> {
    let readme = std::fs::read_to_string(repo("models/README.md")).unwrap();
    let row = readme
        .lines()
        .find(|l| l.starts_with(&format!("| `{model}` |")))
        .unwrap_or_else(|| panic!("models/README.md has no row for {model}"));
    let command = row
        .split('`')
        .find(|cell| cell.starts_with("sef train "))
        .unwrap_or_else(|| panic!("the row of {model} gives no `sef train` command: {row}"));
    command.split_whitespace().skip(1).map(String::from).collect()
}

/// Every file below `dir`, by its path relative to `dir`.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                todo.push(path);
            } else {
                let name = path.strip_prefix(dir).unwrap().to_string_lossy().replace('\\', "/");
                out.insert(name, std::fs::read(&path).unwrap());
            }
        }
    }
    out
}

/// A checkpoint's meta.json without the fingerprints of its network files (nor its own
/// digest, which covers them).
fn without_net_fingerprints(meta: &[u8]) -> serde_json::Value {
    let mut meta: serde_json::Value = serde_json::from_slice(meta).unwrap();
    assert!(
        meta.as_object_mut().unwrap().remove("digest").is_some(),
        "meta.json has its digest"
    );
    for (name, file) in meta["files"].as_object_mut().expect("meta.json lists its files") {
        if name.ends_with(".bpk") {
            file.as_object_mut().unwrap().remove("fingerprint");
        }
    }
    meta
}

#[test]
fn the_env1_model_is_what_its_documented_command_makes() {
    let model = "env1-gated-z";
    let dir = tempfile::tempdir().unwrap();
    let (run, export) = (dir.path().join("run"), dir.path().join("model"));
    let trained = sef_command()
        .args(documented_command(model))
        .arg("--quiet")
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert!(trained.status.success(), "{}", String::from_utf8_lossy(&trained.stderr));
    let exported = sef_command()
        .args(["export", "--checkpoint"])
        .arg(&run)
        .arg("--out")
        .arg(&export)
        .output()
        .unwrap();
    assert!(
        exported.status.success(),
        "{}",
        String::from_utf8_lossy(&exported.stderr)
    );
    let (made, shipped) = (files(&export), files(&repo(&format!("models/{model}"))));
    assert_eq!(made.keys().collect::<Vec<_>>(), shipped.keys().collect::<Vec<_>>());
    let meta = |files: &BTreeMap<String, Vec<u8>>| without_net_fingerprints(&files["checkpoint/meta.json"]);
    assert_eq!(meta(&made), meta(&shipped), "models/{model}/checkpoint/meta.json");
    let compared = |name: &&String| !name.ends_with(".bpk") && !name.ends_with("meta.json");
    for (name, bytes) in made.iter().filter(|(name, _)| compared(name)) {
        assert!(
            *bytes == shipped[name],
            "models/{model}/{name} differs from what its command makes"
        );
    }
    let load = |dir: &Path| sef::train::checkpoint::load(dir).unwrap();
    let (made, shipped) = (load(&export), load(&repo(&format!("models/{model}"))));
    assert!(
        weights(&made) == weights(&shipped),
        "models/{model}: other network parameters than its command makes"
    );
}
