//! Checkpoints: every network and optimizer state (Burn burnpack records), the RNG states,
//! counters and curves, the map text and the config; written to a temporary folder and
//! renamed into place.
//!
//! Layout of `checkpoint/`: `meta.json`, `map.toml`, `starts.txt` (runs with a start table),
//! `curves.csv`, `zmaps.csv`, `nets/<name>.bpk`, `optim/<name>.bpk`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::module::{Module, ModuleMapper, Param};
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use burn::tensor::{DType, Tensor};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{Run, stream};
use crate::agent::Agent;
use crate::backend::Backend;
use crate::config::TrainConfig;
use crate::curves::{self, CurveRow, Table, ZmapRow};
use crate::env::Map;
use crate::env::StartTable;
use crate::error::{Error, Result, read_text};
use crate::files::{Staged, create_dir, fingerprint, previous, replace_dir, swap_dir, write_atomic};
use crate::kind::{self, Kind};
use crate::method::Method;
use crate::provenance::{RUN_RECORD, RunRecord};
use crate::stop::Stop;

/// Bumped whenever the layout changes; newer checkpoints are refused, not misread. Format 3
/// records the length and fingerprint of every file it holds (networks, optimizer states,
/// map, tables), so a file copied in from another run, added or removed is refused, naming
/// it, and (since its `digest`) a fingerprint of its meta.json itself; format 2
/// carries the start table (`starts.txt`); formats 1 and 2 still load, checking what they
/// recorded.
pub const FORMAT_VERSION: u32 = 3;

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Meta {
    format_version: u32,
    sef_version: String,
    map_name: String,
    map_hash: String,
    method: Method,
    iteration: usize,
    env_steps: u64,
    networks: Vec<String>,
    actions_rng: ChaCha8Rng,
    shares_rng: ChaCha8Rng,
    config: TrainConfig,
    /// False for a model export ([`export`]): half-precision networks, no optimizer state,
    /// so it evaluates but cannot resume training.
    #[serde(default = "training_checkpoint")]
    optimizer_state: bool,
    /// Length and fingerprint of every file beside it (by its path in the checkpoint),
    /// checked on load; format 2 recorded the tables only, format 1 none.
    #[serde(default)]
    files: BTreeMap<String, Stamp>,
    /// The fingerprint of this record itself without this field (as written: pretty JSON),
    /// checked on load, so an edit of any value here (the iteration, a generator's state,
    /// a file's stamp) is refused. Checkpoints written before it have none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    digest: Option<String>,
}

impl Meta {
    /// The record as written: pretty JSON with its own `digest`.
    fn into_json(mut self) -> String {
        self.digest = None;
        let digest = fingerprint(serde_json::to_string_pretty(&self).expect("meta serializes").as_bytes());
        self.digest = Some(digest);
        serde_json::to_string_pretty(&self).expect("meta serializes")
    }

    /// Checks the record against its own digest, if it has one (`path`: its file).
    fn check_digest(mut self, path: &Path) -> Result<Self> {
        if let Some(want) = self.digest.take() {
            let got = fingerprint(serde_json::to_string_pretty(&self).expect("meta serializes").as_bytes());
            if got != want {
                return Err(Error::invalid(
                    path.display().to_string(),
                    format!(
                        "its values have fingerprint {got}, but it records {want}: meta.json was edited (an iteration, a generator's state, a file's stamp): restore it"
                    ),
                ));
            }
        }
        Ok(self)
    }
}

/// Checks that checkpoint folder `dir` holds exactly the files its record stamps: none
/// missing (a start table removed would fall back to the map's), none added (a network of
/// another run dropped in beside).
fn check_listing(dir: &Path, stamps: &BTreeMap<String, Stamp>) -> Result<()> {
    fn walk(dir: &Path, prefix: &str, out: &mut Vec<String>) -> Result<()> {
        for e in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?.flatten() {
            let name = format!("{prefix}{}", e.file_name().to_string_lossy());
            if e.path().is_dir() {
                let before = out.len();
                walk(&e.path(), &format!("{name}/"), out)?;
                if out.len() == before {
                    // A folder with no file in it is no file the record stamps either.
                    out.push(format!("{name}/"));
                }
            } else if name != "meta.json" {
                out.push(name);
            }
        }
        Ok(())
    }
    let mut held = Vec::new();
    walk(dir, "", &mut held)?;
    if let Some(extra) = held.iter().find(|f| !stamps.contains_key(*f)) {
        return Err(Error::invalid(
            dir.join(extra).display().to_string(),
            "not recorded by the checkpoint's meta.json, which records every file it holds: the file was put there from elsewhere; remove it",
        ));
    }
    if let Some(gone) = stamps.keys().find(|f| !dir.join(f).is_file()) {
        return Err(Error::invalid(
            dir.join(gone).display().to_string(),
            "recorded by the checkpoint's meta.json but missing: the checkpoint is damaged; restore the file",
        ));
    }
    Ok(())
}

/// What a file held when the checkpoint was written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Stamp {
    bytes: usize,
    fingerprint: String,
}

impl Stamp {
    fn of(bytes: &[u8]) -> Self {
        Stamp {
            bytes: bytes.len(),
            fingerprint: fingerprint(bytes),
        }
    }
}

/// Reads `name` from checkpoint folder `dir`, checked against its stamp in `stamps` if any.
fn read_stamped(dir: &Path, name: &str, stamps: &BTreeMap<String, Stamp>, format: u32) -> Result<String> {
    let bytes = read_checked(dir, name, stamps, format)?;
    String::from_utf8(bytes).map_err(|_| Error::invalid(dir.join(name).display().to_string(), "not UTF-8 text"))
}

/// The bytes of checkpoint file `name` in `dir`, checked against the length and fingerprint
/// the checkpoint recorded for it; a checkpoint of format 3 or later (`format`) must have
/// recorded one, so a file copied in from another run is refused.
fn read_checked(dir: &Path, name: &str, stamps: &BTreeMap<String, Stamp>, format: u32) -> Result<Vec<u8>> {
    let path = dir.join(name);
    let bytes = bytes_of(&path)?;
    match stamps.get(name) {
        Some(want) => {
            let got = Stamp::of(&bytes);
            if got != *want {
                return Err(Error::invalid(
                    path.display().to_string(),
                    format!(
                        "{} bytes with fingerprint {}, but the checkpoint recorded {} bytes with {}: the file is damaged, truncated or another run's",
                        got.bytes, got.fingerprint, want.bytes, want.fingerprint
                    ),
                ));
            }
        }
        None if format >= 3 => {
            return Err(Error::invalid(
                path.display().to_string(),
                "not recorded by the checkpoint's meta.json, which records every file it holds: the file was put there from elsewhere",
            ));
        }
        None => {}
    }
    Ok(bytes)
}

fn training_checkpoint() -> bool {
    true
}

/// Casts every parameter to half precision (model exports: half the size; loading casts back).
struct ToHalf;

impl ModuleMapper for ToHalf {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        param.map(|t| t.cast(DType::F16))
    }
}

fn bytes_of(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// Writes the run's checkpoint to `dir` atomically (staged in a sibling, then renamed).
pub fn save(run: &Run, dir: &Path) -> Result<()> {
    let (meta, data) = files(run, true);
    write(with_meta(meta, data), dir)
}

/// Writes a model for shipping into folder `out`: `checkpoint/` with the networks in half
/// precision, the map, start table and curves, no optimizer state (a few MB; evaluates,
/// draws, but does not resume), beside the run's `config.toml` and `run.toml`. `out` must
/// be new, empty or an earlier export, which is replaced whole; anything else (a run, the
/// exported one included, or other files) is refused. Staged beside `out` and moved into
/// place, so an interrupted export leaves `out` as it was.
pub fn export(run: &Run, out: &Path, stop: &Stop) -> Result<()> {
    kind::check(out, Kind::Export)?;
    // The folder itself, however it is named (`model/`, `.`, a link to it), is replaced.
    let out = &crate::files::resolved(out);
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        create_dir(parent)?;
    }
    // What a killed export left beside it goes first.
    crate::files::remove_stale_temporaries(
        out.parent().unwrap_or(Path::new("/")),
        out.file_name().and_then(|n| n.to_str()),
    );
    let staged = Staged::beside(out)?;
    let dir = staged.path();
    kind::mark(dir, Kind::Export)?;
    create_dir(&dir.join("checkpoint"))?;
    let (meta, data) = files(run, false);
    write_files(with_meta(meta, data), &dir.join("checkpoint"))?;
    write_atomic(&dir.join("config.toml"), run.config.to_toml().as_bytes())?;
    write_atomic(&dir.join(RUN_RECORD), run.record().to_toml().as_bytes())?;
    // The last point to stop: the staged folder goes as it drops, `out` stays as it was.
    stop.point("the export")?;
    swap_dir(staged, out)
}

/// Whether the checkpoint in `dir` holds optimizer state (a training checkpoint).
pub fn is_training(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join("meta.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_none_or(|m| m.get("optimizer_state").and_then(|v| v.as_bool()) != Some(false))
}

/// A checkpoint's files, serialised, for [`write`] to write later (on another thread while
/// the run goes on).
pub fn stage(run: &Run) -> Result<StagedCheckpoint> {
    let (meta, data) = files(run, true);
    Ok(StagedCheckpoint {
        meta,
        files: data.collect::<Result<_>>()?,
    })
}

/// A checkpoint serialised on the run's thread ([`stage`]), for another thread to write
/// ([`StagedCheckpoint::write`]): its files, and its record, which takes their stamps there.
pub struct StagedCheckpoint {
    meta: Meta,
    files: Vec<File>,
}

impl StagedCheckpoint {
    /// Stamps the files, then writes them and the record into `dir` ([`write`]).
    pub fn write(self, dir: &Path) -> Result<()> {
        write(with_meta(self.meta, self.files.into_iter().map(Ok)), dir)
    }
}

/// About how many bytes [`stage`] holds for `run`: θ and the optimizer's mean squares, f32.
pub fn staged_size(run: &Run) -> usize {
    8 * run.agent.all().map(|t| t.net.num_params()).sum::<usize>()
}

/// One file of a checkpoint: its path in the checkpoint folder and its bytes.
pub type File = (String, Bytes);

/// The run's checkpoint: its record (without the files' stamps) and every other file, each
/// serialised when it is reached (so writing them one by one holds one network's bytes at a
/// time).
fn files(run: &Run, optimizer_state: bool) -> (Meta, impl Iterator<Item = Result<File>> + '_) {
    let record_err = |what: &str, e: burn::store::RecordError| {
        Error::invalid(what.to_string(), format!("could not serialise: {e:?}"))
    };
    let nets = run.agent.all().flat_map(move |t| {
        let net = move || {
            let net = if optimizer_state {
                t.net.clone()
            } else {
                t.net.clone().map(&mut ToHalf)
            };
            let bytes = net.into_record().into_bytes().map_err(|e| record_err(&t.name, e))?;
            Ok((format!("nets/{}.bpk", t.name), bytes))
        };
        let optim = move || {
            let bytes = t.optim.into_bytes().map_err(|e| record_err(&t.name, e))?;
            Ok((format!("optim/{}.bpk", t.name), bytes))
        };
        let optim = optimizer_state.then_some(optim);
        std::iter::once(net()).chain(optim.map(|f| f()))
    });
    let table = run.start_table.as_ref().map(|t| (STARTS, t.text.clone()));
    let texts = [
        ("map.toml", run.map.source.clone()),
        (CurveRow::<f32>::FILE, run.curves_csv()),
        (ZmapRow::FILE, run.zmaps_csv()),
    ]
    .into_iter()
    .chain(table)
    .map(|(name, text)| Ok((name.to_string(), Bytes::from_bytes_vec(text.into_bytes()))));
    let meta = Meta {
        format_version: FORMAT_VERSION,
        sef_version: env!("CARGO_PKG_VERSION").to_string(),
        map_name: run.map.name.clone(),
        map_hash: run.map.hash(),
        method: run.config.method,
        iteration: run.iteration,
        env_steps: run.env_steps,
        networks: run.agent.all().map(|t| t.name.clone()).collect(),
        actions_rng: run.actions.clone(),
        shares_rng: run.shares.clone(),
        config: run.config.clone(),
        optimizer_state,
        files: BTreeMap::new(),
        digest: None,
    };
    (meta, nets.chain(texts))
}

/// `files` followed by `meta.json`, last (a folder with it is complete), which records the
/// length and fingerprint of each file as it went by.
fn with_meta(mut meta: Meta, files: impl Iterator<Item = Result<File>>) -> impl Iterator<Item = Result<File>> {
    let stamps = std::rc::Rc::new(std::cell::RefCell::new(BTreeMap::new()));
    let record = stamps.clone();
    let stamped = files.inspect(move |file| {
        if let Ok((name, bytes)) = file {
            record.borrow_mut().insert(name.clone(), Stamp::of(bytes));
        }
    });
    let json = std::iter::once_with(move || {
        meta.files = stamps.take();
        let json = meta.into_json();
        Ok(("meta.json".to_string(), Bytes::from_bytes_vec(json.into_bytes())))
    });
    stamped.chain(json)
}

/// Writes `files` to a folder staged beside `dir`, then renames it into place (keeping the
/// checkpoint it replaces as `checkpoint.prev`): `dir` or its previous is complete at every
/// instant.
fn write(files: impl IntoIterator<Item = Result<File>>, dir: &Path) -> Result<()> {
    let staged = Staged::beside(dir)?;
    write_files(files, staged.path())?;
    replace_dir(staged, dir)
}

/// The start table's copy in a checkpoint.
const STARTS: &str = "starts.txt";

/// Writes `files` into folder `dir`, each atomically.
fn write_files(files: impl IntoIterator<Item = Result<File>>, dir: &Path) -> Result<()> {
    for file in files {
        let (name, bytes) = file?;
        let path = dir.join(&name);
        // Not create_dir_all: a staged folder removed under it (a second Ctrl-C) must stay
        // removed.
        if let Some(folder) = path.parent().filter(|f| !f.is_dir()) {
            std::fs::create_dir(folder).map_err(|e| Error::io(folder, e))?;
        }
        write_atomic(&path, &bytes)?;
    }
    Ok(())
}

/// Iterations completed by the checkpoint in `dir`, if it holds a readable one.
pub fn completed_iterations(dir: &Path) -> Option<usize> {
    let text = std::fs::read_to_string(dir.join("meta.json")).ok()?;
    let meta: serde_json::Value = serde_json::from_str(&text).ok()?;
    meta.get("iteration")?.as_u64().map(|i| i as usize)
}

/// The checkpoint folder for `path`: a checkpoint folder itself, or a run folder holding
/// one; when a crash fell between the two renames of a save, the previous checkpoint.
pub fn resolve(path: &Path) -> Result<PathBuf> {
    // A save moves a complete checkpoint in whole: one without its meta.json is damaged,
    // not the crash between the two renames (when `checkpoint/` is not there at all).
    let current = path.join("checkpoint");
    let there = std::fs::symlink_metadata(&current).is_ok();
    if there && !current.join("meta.json").is_file() && !path.join("meta.json").is_file() {
        return Err(Error::invalid(
            current.display().to_string(),
            format!(
                "holds no meta.json, which every checkpoint has: it is damaged; restore it, or move {} in its place to go on from the checkpoint before it",
                previous(&current).display()
            ),
        ));
    }
    let candidates = [
        path.to_path_buf(),
        path.join("checkpoint"),
        previous(&path.join("checkpoint")),
    ];
    candidates
        .into_iter()
        .find(|c| c.join("meta.json").is_file())
        .ok_or_else(|| {
            Error::invalid(
                path.display().to_string(),
                "not a checkpoint: no meta.json here or in checkpoint/ below it",
            )
        })
}

/// Loads a run from a checkpoint (or a run folder), checking that everything matches.
pub fn load(path: &Path) -> Result<Run> {
    load_with(path, None)
}

/// [`load`], onto another backend than the one the run was trained on.
pub fn load_with(path: &Path, backend: Option<Backend>) -> Result<Run> {
    let dir = resolve(path)?;
    let meta_path = dir.join("meta.json");
    let meta_text = read_text(&meta_path)?;
    let version: serde_json::Value = serde_json::from_str(&meta_text).map_err(|e| {
        Error::invalid(
            meta_path.display().to_string(),
            format!("corrupt checkpoint metadata: {e}"),
        )
    })?;
    if let Some(v) = version
        .get("format_version")
        .and_then(|v| v.as_u64())
        .filter(|&v| v > FORMAT_VERSION as u64)
    {
        return Err(Error::invalid(
            meta_path.display().to_string(),
            format!("checkpoint format {v} is newer than this sef understands ({FORMAT_VERSION}); upgrade sef"),
        ));
    }
    let meta: Meta = serde_json::from_str(&meta_text).map_err(|e| {
        Error::invalid(
            meta_path.display().to_string(),
            format!("corrupt checkpoint metadata: {e}"),
        )
    })?;
    let meta = meta.check_digest(&meta_path)?;
    if meta.format_version >= 3 {
        check_listing(&dir, &meta.files)?;
    }

    let map_path = dir.join("map.toml");
    let map = Map::parse_as(
        &read_stamped(&dir, "map.toml", &meta.files, meta.format_version)?,
        &map_path.display().to_string(),
        &meta.config.map,
    )?;
    if map.hash() != meta.map_hash || map.name != meta.map_name {
        return Err(Error::invalid(
            map_path.display().to_string(),
            format!(
                "the map does not match the checkpoint's (expected {} with hash {})",
                meta.map_name, meta.map_hash
            ),
        ));
    }
    // The table the run trained with: the checkpoint's copy (format 2), else the file its
    // map names (format 1, which kept none).
    let start_table = if dir.join(STARTS).is_file() {
        Some(StartTable {
            text: read_stamped(&dir, STARTS, &meta.files, meta.format_version)?,
            origin: dir.join(STARTS).display().to_string(),
        })
    } else {
        meta.config.start_table(&map)?
    };
    let mut config = meta.config;
    if let Some(b) = backend {
        config.backend = b;
    }
    let mut agent = Agent::new(
        &map,
        config.method == Method::Compound,
        config.method == Method::Z,
        &config,
        &config.backend.device()?,
        &mut stream(0, 0),
    );
    let names: Vec<String> = agent.all().map(|t| t.name.clone()).collect();
    if names != meta.networks {
        return Err(Error::invalid(
            meta_path.display().to_string(),
            format!("networks {:?} do not match the method's {names:?}", meta.networks),
        ));
    }
    for t in agent.all_mut() {
        let net_path = dir.join("nets").join(format!("{}.bpk", t.name));
        let bad = |e: burn::store::RecordError| {
            Error::invalid(
                net_path.display().to_string(),
                format!("cannot load network {}: {e:?}", t.name),
            )
        };
        let bytes = read_checked(&dir, &format!("nets/{}.bpk", t.name), &meta.files, meta.format_version)?;
        let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes))
            .map_err(bad)?
            .cast_to_module_dtype();
        t.net = t.net.clone().try_load_record(record).map_err(bad)?;
        if !meta.optimizer_state {
            continue;
        }
        let opt_path = dir.join("optim").join(format!("{}.bpk", t.name));
        let bytes = read_checked(&dir, &format!("optim/{}.bpk", t.name), &meta.files, meta.format_version)?;
        t.optim = t.optim.clone().from_bytes(Bytes::from_bytes_vec(bytes)).map_err(|e| {
            Error::invalid(
                opt_path.display().to_string(),
                format!("cannot load optimizer state of {}: {e:?}", t.name),
            )
        })?;
    }
    let mut run = Run::with_agent(config, map, agent, start_table)?;
    // The run folder's record beside the checkpoint names the run it holds.
    let folder = if dir == path { path.parent() } else { Some(path) };
    if let Some(record) = folder.map(RunRecord::load).transpose()?.flatten()
        && record.id != run.identity().id
    {
        return Err(Error::invalid(
            dir.display().to_string(),
            format!(
                "holds run {} but the folder's {RUN_RECORD} records run {}: the checkpoint is another run's (copied in whole?); put back the run's own",
                run.identity().id,
                record.id
            ),
        ));
    }
    run.resumable = meta.optimizer_state;
    run.iteration = meta.iteration;
    run.env_steps = meta.env_steps;
    run.actions = meta.actions_rng;
    run.shares = meta.shares_rng;
    run.curves = table_body::<CurveRow<f32>>(&dir, &meta.files, meta.format_version)?;
    run.zmaps = table_body::<ZmapRow>(&dir, &meta.files, meta.format_version)?;
    Ok(run)
}

/// The rows of a checkpoint's table, its bytes checked against the checkpoint's record.
fn table_body<T: Table>(dir: &Path, stamps: &BTreeMap<String, Stamp>, format: u32) -> Result<String> {
    let text = read_stamped(dir, T::FILE, stamps, format)?;
    curves::body::<T>(&text, &dir.join(T::FILE).display().to_string())
}
