//! Files and paths: atomic output (every file is written to a temporary sibling and renamed
//! into place, so a run killed at any moment leaves either the old complete file or the new
//! one), and the paths a config names, normalised.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, Result};

/// `path` with its `.` and `name/..` components folded away (lexically, no file system
/// access), and relative to the working directory when it lies below it:
/// `configs/paper/../maps/map1.toml` is `configs/maps/map1.toml`.
pub fn normalize(path: &Path) -> PathBuf {
    let out = folded(path);
    if out.is_absolute()
        && let Ok(cwd) = std::env::current_dir()
        && let Ok(rel) = out.strip_prefix(&cwd)
        && !rel.as_os_str().is_empty()
    {
        return rel.to_path_buf();
    }
    out
}

/// `path` with its `.` and `name/..` components folded away, lexically.
fn folded(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir if matches!(out.components().next_back(), Some(Component::Normal(_))) => {
                out.pop();
            }
            c => out.push(c),
        }
    }
    out
}

/// `path` as seen from folder `base`: relative (with `..` where needed) when both are on
/// one root, else absolute. Both are taken from the working directory when relative.
pub fn relative_to(path: &Path, base: &Path) -> PathBuf {
    use std::path::Component;
    let absolute = |p: &Path| {
        let p = if p.is_absolute() {
            p.to_path_buf()
        } else {
            std::env::current_dir().unwrap_or_default().join(p)
        };
        // Lexically, like `normalize`, but never relative to the working directory.
        let mut out = PathBuf::new();
        for c in p.components() {
            match c {
                Component::CurDir => {}
                Component::ParentDir => {
                    out.pop();
                }
                c => out.push(c),
            }
        }
        out
    };
    let (path, base) = (absolute(path), absolute(base));
    let (p, b): (Vec<Component>, Vec<Component>) = (path.components().collect(), base.components().collect());
    if p.first() != b.first() {
        return path;
    }
    let common = p.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &p[common..] {
        out.push(c);
    }
    out
}

/// Temporary files and folders being written now, so that a second Ctrl-C, which ends the
/// process at once, can remove them ([`remove_in_flight`]): nothing half-written stays.
static IN_FLIGHT: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Distinguishes the temporaries of one process's threads.
static TEMP_COUNT: AtomicU64 = AtomicU64::new(0);

/// A temporary name beside `path`, unique to this process and call, ending in `path`'s own
/// name (so its extension still tells a format, as plotters' PNG writer needs), registered
/// in flight until [`Temporary`] is dropped.
struct Temporary(PathBuf);

impl Temporary {
    fn beside(path: &Path) -> Self {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let n = TEMP_COUNT.fetch_add(1, Ordering::Relaxed);
        let tmp = path.with_file_name(format!(".tmp-{}-{n}-{name}", std::process::id()));
        lock_in_flight().push(tmp.clone());
        Temporary(tmp)
    }
}

impl Drop for Temporary {
    fn drop(&mut self) {
        lock_in_flight().retain(|p| p != &self.0);
    }
}

fn lock_in_flight() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    IN_FLIGHT.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Whether `name` is one of [`Temporary`]'s names (`.tmp-<pid>-<n>-<name>`), and no
/// user's file that happens to start with `.tmp-`.
fn is_temporary(name: &str) -> bool {
    let Some(rest) = name.strip_prefix(".tmp-") else {
        return false;
    };
    let mut parts = rest.splitn(3, '-');
    let number = |p: Option<&str>| p.is_some_and(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()));
    number(parts.next()) && number(parts.next()) && parts.next().is_some()
}

/// Whether `name` is one of sef's bookkeeping files in a folder (its locks, the temporaries
/// of a write in progress or of a killed one), which do not make the folder hold anything.
pub fn is_bookkeeping(name: &str) -> bool {
    name == LOCK_FILE || name == CELLS_LOCK || is_temporary(name)
}

/// Whether process `pid` is running (where the system cannot tell, it is taken to be).
fn alive(pid: u32) -> bool {
    if cfg!(target_os = "linux") {
        Path::new(&format!("/proc/{pid}")).exists()
    } else {
        true
    }
}

/// Removes the temporaries in `dir` (those for `name` only, if given) that no process is
/// writing: a killed process's leftovers. Another live process's, and this one's in flight,
/// stay (a report staging in a run folder while the run resumes, two commands starting in
/// one new folder).
pub fn remove_stale_temporaries(dir: &Path, name: Option<&str>) {
    let Ok(entries) = fs::read_dir(dir) else { return };
    let in_flight = lock_in_flight().clone();
    let me = std::process::id();
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        if !is_temporary(&file) || name.is_some_and(|n| !file.ends_with(&format!("-{n}"))) {
            continue;
        }
        let pid: u32 = file[".tmp-".len()..]
            .split('-')
            .next()
            .and_then(|p| p.parse().ok())
            .unwrap_or(0);
        let p = e.path();
        let stale = if pid == me {
            !in_flight.contains(&p)
        } else {
            !alive(pid)
        };
        if stale {
            let _ = fs::remove_dir_all(&p).or_else(|_| fs::remove_file(&p));
        }
    }
}

/// Blocks until this process holds the lock file `path` (made if missing), for a short
/// read-check-write of a file that several processes share (an experiment's settings).
pub fn lock_file(path: &Path) -> Result<fs::File> {
    let file = fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(|e| Error::io(path, e))?;
    file.lock().map_err(|e| Error::io(path, e))?;
    Ok(file)
}

/// Removes every temporary file or folder this process is writing, and ends the process
/// with `status` while no thread can start another: for an exit that cannot wait for the
/// writes to finish (a second Ctrl-C). The real files stay as they were.
pub fn exit_removing_in_flight(status: i32) -> ! {
    // Held to the end: a writer that would make a new temporary waits for it, forever.
    let in_flight = lock_in_flight();
    for p in in_flight.iter() {
        let _ = fs::remove_dir_all(p).or_else(|_| fs::remove_file(p));
    }
    std::process::exit(status)
}

/// A short stable fingerprint of `bytes` (64-bit FNV-1a, hex): map identities and the
/// checks of checkpoint files.
pub fn fingerprint(bytes: &[u8]) -> String {
    format!("{:016x}", fnv1a(bytes))
}

/// The 64-bit FNV-1a hash of `bytes`: stable across platforms and versions.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

/// An advisory lock on a folder, held while this value lives; the operating system releases
/// it when the process ends, however it ends, so a killed run leaves no stale lock.
#[derive(Debug)]
pub struct FolderLock {
    _file: fs::File,
    dir: PathBuf,
}

impl FolderLock {
    /// The folder this lock holds.
    pub fn path(&self) -> &Path {
        &self.dir
    }
}

/// The lock file [`lock_folder`] keeps in a folder.
pub const LOCK_FILE: &str = ".sef.lock";

/// The lock file under which an experiment folder's records are read and written.
pub const CELLS_LOCK: &str = ".sef.cells.lock";

/// Locks folder `dir` (made if missing) for this process: one sef process per run folder.
/// Fails at once, naming the folder and the holder's PID, when another process holds it
/// ([`Error::Busy`]). Temporaries that a killed process left in the folder are removed: with
/// the lock held, nobody else writes there.
pub fn lock_folder(dir: &Path) -> Result<FolderLock> {
    create_dir(dir)?;
    let path = dir.join(LOCK_FILE);
    let mut file = fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(|e| Error::io(&path, e))?;
    match file.try_lock() {
        Ok(()) => {
            let pid = std::process::id().to_string();
            file.set_len(0)
                .and_then(|()| file.write_all(pid.as_bytes()))
                .map_err(|e| Error::io(&path, e))?;
            remove_stale_temporaries(dir, None);
            Ok(FolderLock {
                _file: file,
                dir: dir.to_path_buf(),
            })
        }
        Err(fs::TryLockError::WouldBlock) => Err(busy(dir, &path)),
        Err(fs::TryLockError::Error(e)) => Err(Error::io(&path, e)),
    }
}

/// Fails as [`lock_folder`] does when another process holds folder `dir`'s lock, writing
/// nothing: for a command about to refuse the folder for another reason.
pub fn check_not_busy(dir: &Path) -> Result<()> {
    let path = dir.join(LOCK_FILE);
    let Ok(file) = fs::File::open(&path) else {
        return Ok(());
    };
    match file.try_lock_shared() {
        Ok(()) => Ok(()),
        Err(fs::TryLockError::WouldBlock) => Err(busy(dir, &path)),
        Err(fs::TryLockError::Error(e)) => Err(Error::io(&path, e)),
    }
}

/// The error of folder `dir` whose lock file `lock` another process holds, naming its PID.
fn busy(dir: &Path, lock: &Path) -> Error {
    let holder = fs::read_to_string(lock).unwrap_or_default();
    let holder = holder.trim();
    let holder = if holder.is_empty() { "unknown" } else { holder };
    Error::Busy(format!(
        "{}: in use by another sef process (PID {holder}); wait for it to finish or stop it",
        dir.display()
    ))
}

/// Writes `bytes` to `path` atomically (temp file, fsync, rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_with(path, |tmp| fs::write(tmp, bytes).map_err(|e| Error::io(path, e)))
}

/// Writes `path` atomically through `write`, which makes the file at the temporary path it
/// is given (its name ends in `path`'s name); then fsync and rename. On failure the
/// temporary is removed and `path` is untouched.
pub fn write_atomic_with(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = Temporary::beside(path);
    let result = write(&tmp.0).and_then(|()| {
        fs::File::open(&tmp.0)
            .and_then(|f| f.sync_all())
            .and_then(|()| fs::rename(&tmp.0, path))
            .map_err(|e| Error::io(path, e))
    });
    if result.is_err() {
        let _ = fs::remove_file(&tmp.0);
    }
    result
}

/// A folder staged beside `dest` ([`Temporary`]'s naming), made empty, for [`replace_dir`] or
/// [`swap_dir`] to move into place; removed if dropped before.
pub struct Staged(Temporary);

impl Staged {
    pub fn beside(dest: &Path) -> Result<Self> {
        let t = Temporary::beside(dest);
        create_dir(&t.0)?;
        Ok(Staged(t))
    }

    pub fn path(&self) -> &Path {
        &self.0.0
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if self.0.0.exists() {
            let _ = fs::remove_dir_all(&self.0.0);
        }
    }
}

/// Moves `path` aside to `path.old-K`, the first K free, and returns where it went
/// (`--force`: nothing is deleted).
pub fn move_aside(path: &Path) -> Result<PathBuf> {
    let d = path.display();
    let aside = (1..)
        .map(|k| PathBuf::from(format!("{d}.old-{k}")))
        .find(|p| !p.exists())
        .expect("a free name");
    fs::rename(path, &aside).map_err(|e| Error::io(path, e))?;
    Ok(aside)
}

/// Creates a folder and its parents, naming it in the error; a file (or a parent that is
/// one) where the folder should be is named as such, not as the system's "File exists".
pub fn create_dir(path: &Path) -> Result<()> {
    if let Some(file) = path.ancestors().find(|p| p.is_file()) {
        return Err(Error::invalid(
            path.display().to_string(),
            format!(
                "{} is a file, where a folder is to be made: name a folder (a new one, or one that holds what this command writes)",
                file.display()
            ),
        ));
    }
    fs::create_dir_all(path).map_err(|e| Error::io(path, e))
}

/// The previous checkpoint kept beside `dest` (`checkpoint.prev`).
pub fn previous(dest: &Path) -> PathBuf {
    dest.with_extension("prev")
}

/// Replaces folder `dest` by the complete folder `staged`, keeping the one it replaces as
/// [`previous`]: at every instant `dest` or its previous holds a complete folder.
pub fn replace_dir(staged: Staged, dest: &Path) -> Result<()> {
    let prev = previous(dest);
    if dest.exists() {
        if prev.exists() {
            fs::remove_dir_all(&prev).map_err(|e| Error::io(&prev, e))?;
        }
        fs::rename(dest, &prev).map_err(|e| Error::io(dest, e))?;
    }
    fs::rename(staged.path(), dest).map_err(|e| Error::io(dest, e))
}

/// Replaces folder `dest` (if any) by the complete folder `staged` and removes the old one:
/// for folders with no history to keep (a model export).
pub fn swap_dir(staged: Staged, dest: &Path) -> Result<()> {
    // In one step where the system can: `dest` is the old folder or the new, at every instant.
    if dest.is_dir() && exchange(staged.path(), dest).map_err(|e| Error::io(dest, e))? {
        return Ok(());
        // `staged`, now the replaced folder, is removed as it drops.
    }
    let old = Staged::beside(dest)?;
    fs::remove_dir(old.path()).map_err(|e| Error::io(old.path(), e))?;
    if dest.exists() {
        fs::rename(dest, old.path()).map_err(|e| Error::io(dest, e))?;
    }
    fs::rename(staged.path(), dest).map_err(|e| Error::io(dest, e))
    // `old`, the replaced folder, is removed as it drops.
}

/// Swaps folders `a` and `b` atomically (Linux's `renameat2` with `RENAME_EXCHANGE`); false
/// where the system cannot, for the caller's two renames.
#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<bool> {
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| std::ffi::CString::new(p.as_os_str().as_bytes()).map_err(std::io::Error::other);
    let (a, b) = (c(a)?, c(b)?);
    // SAFETY: both are NUL-terminated paths that outlive the call; the call reads nothing else.
    let r = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            a.as_ptr(),
            libc::AT_FDCWD,
            b.as_ptr(),
            libc::RENAME_EXCHANGE,
        )
    };
    if r == 0 {
        return Ok(true);
    }
    let e = std::io::Error::last_os_error();
    match e.raw_os_error() {
        // An old kernel or a file system without the exchange.
        Some(libc::ENOSYS | libc::EINVAL) => Ok(false),
        _ => Err(e),
    }
}

#[cfg(not(target_os = "linux"))]
fn exchange(_: &Path, _: &Path) -> std::io::Result<bool> {
    Ok(false)
}

/// `path` as the file system has it: absolute, its links and `.`/`..` resolved (the part
/// that exists canonicalized, the rest appended), so that `run/`, `run/.`, `a/../run` and a
/// link to the run all name the run's own folder.
pub fn resolved(path: &Path) -> PathBuf {
    let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let parts: Vec<std::path::Component> = absolute.components().collect();
    for k in (1..=parts.len()).rev() {
        let prefix: PathBuf = parts[..k].iter().collect();
        if let Ok(real) = fs::canonicalize(&prefix) {
            let mut out = real;
            out.extend(&parts[k..]);
            return folded(&out);
        }
    }
    folded(&absolute)
}

/// `path` as a POSIX shell word, for a command a message tells the user to paste: as it is
/// when every character is plain, else in single quotes (a quote inside written `'\''`), so
/// spaces, quotes and newlines survive the paste; `./` before a name that starts with `-`.
pub fn shell_quoted(path: &Path) -> String {
    let mut text = path.display().to_string();
    // A relative name that starts with `-` would be read as an option.
    if text.starts_with('-') {
        text = format!("./{text}");
    }
    let plain = |c: char| c.is_ascii_alphanumeric() || "_-./+=:,@%".contains(c);
    if !text.is_empty() && text.chars().all(plain) {
        return text;
    }
    format!("'{}'", text.replace('\'', "'\\''"))
}
