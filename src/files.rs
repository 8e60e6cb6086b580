//! Files and paths: atomic output (every file is written to a temporary sibling and renamed
//! into place, so a run killed at any moment leaves either the old complete file or the new
//! one), and the paths a config names, normalised.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// `path` with its `.` and `name/..` components folded away (lexically, no file system
/// access), and relative to the working directory when it lies below it:
/// `configs/paper/../maps/map1.toml` is `configs/maps/map1.toml`.
pub fn normalize(path: &Path) -> PathBuf {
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
    if out.is_absolute()
        && let Ok(cwd) = std::env::current_dir()
        && let Ok(rel) = out.strip_prefix(&cwd)
        && !rel.as_os_str().is_empty()
    {
        return rel.to_path_buf();
    }
    out
}

fn temp_sibling(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp{}", std::process::id()))
}

/// A short stable fingerprint of `bytes` (64-bit FNV-1a, hex): map identities and the
/// checks of checkpoint files.
pub fn fingerprint(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf29ce484222325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    format!("{h:016x}")
}

/// An advisory lock on a folder, held while this value lives; the operating system releases
/// it when the process ends, however it ends, so a killed run leaves no stale lock.
#[derive(Debug)]
pub struct FolderLock {
    _file: fs::File,
}

/// Locks folder `dir` (made if missing) for this process: one sef process per output folder.
/// Fails at once, naming the folder and the holder's PID, when another process holds it.
pub fn lock_folder(dir: &Path) -> Result<FolderLock> {
    create_dir(dir)?;
    let path = dir.join(".sef.lock");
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
            Ok(FolderLock { _file: file })
        }
        Err(fs::TryLockError::WouldBlock) => {
            let holder = fs::read_to_string(&path).unwrap_or_default();
            let holder = holder.trim();
            let holder = if holder.is_empty() { "unknown" } else { holder };
            Err(Error::invalid(
                dir.display().to_string(),
                format!("in use by another sef process (PID {holder}); wait for it to finish or stop it"),
            ))
        }
        Err(fs::TryLockError::Error(e)) => Err(Error::io(&path, e)),
    }
}

/// Writes `bytes` to `path` atomically (temp file, fsync, rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = temp_sibling(path);
    let result = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

/// Creates a folder and its parents, naming it in the error.
pub fn create_dir(path: &Path) -> Result<()> {
    fs::create_dir_all(path).map_err(|e| Error::io(path, e))
}

/// The previous checkpoint kept beside `dest` (`checkpoint.prev`).
pub fn previous(dest: &Path) -> PathBuf {
    dest.with_extension("prev")
}

/// Replaces folder `dest` by the complete folder `staged`, keeping the one it replaces as
/// [`previous`]: at every instant `dest` or its previous holds a complete folder.
pub fn replace_dir(staged: &Path, dest: &Path) -> Result<()> {
    let prev = previous(dest);
    if dest.exists() {
        if prev.exists() {
            fs::remove_dir_all(&prev).map_err(|e| Error::io(&prev, e))?;
        }
        fs::rename(dest, &prev).map_err(|e| Error::io(dest, e))?;
    }
    fs::rename(staged, dest).map_err(|e| Error::io(dest, e))
}
