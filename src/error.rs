//! One error type for the library: every failure a user can cause names the file or field
//! at fault and what was expected, so the CLI can print it and exit non-zero.

use std::path::Path;

/// Everything that can go wrong in sef.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Bad input in a file or a value: `what` names the file (and line/field), `message` the fault.
    #[error("{what}: {message}")]
    Invalid { what: String, message: String },
    /// An operating-system error while reading or writing `path`.
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// SIGINT or SIGTERM arrived; the work stopped after writing checkpoints. The text says
    /// how to continue.
    #[error("interrupted: {0}")]
    Interrupted(String),
    /// Another sef process holds the folder (its lock); the text names it and the holder.
    #[error("{0}")]
    Busy(String),
    /// A NaN or infinity appeared during training.
    #[error("numerical fault: {0}")]
    Numerical(String),
}

impl Error {
    /// Bad input found in `what` (a file, a file and line, or a config field).
    pub fn invalid(what: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid {
            what: what.into(),
            message: message.into(),
        }
    }

    /// `Ok` when `ok`, else bad input in `what` with "expected {expected}".
    pub fn require(ok: bool, what: impl Into<String>, expected: impl Into<String>) -> Result<()> {
        if ok {
            Ok(())
        } else {
            Err(Error::invalid(what, format!("expected {}", expected.into())))
        }
    }

    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.display().to_string(),
            source,
        }
    }
}

pub type Result<T> = std::result::Result<T, Error>;

/// Reads a whole text file, naming it in the error.
pub fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| Error::io(path, e))
}

/// The largest input file a user hands sef (a map, start table or config): far above any
/// real one (the paper's start tables are 240 kB), so that a
/// wrong path to a huge file is refused instead of read into memory.
pub const INPUT_LIMIT: u64 = 16 << 20;

/// Reads an input file ([`INPUT_LIMIT`]), naming it in the error.
pub fn read_input(path: &Path) -> Result<String> {
    use std::io::Read;
    let mut text = String::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(INPUT_LIMIT + 1).read_to_string(&mut text))
        .map_err(|e| Error::io(path, e))?;
    if text.len() as u64 > INPUT_LIMIT {
        return Err(Error::invalid(
            path.display().to_string(),
            format!("larger than {} MiB: not a sef input file", INPUT_LIMIT >> 20),
        ));
    }
    Ok(text)
}

impl Error {
    /// A TOML parse error in `origin`, with its line and column, and for an unknown key the
    /// nearest valid name.
    pub fn toml(origin: &str, what: &str, text: &str, e: &toml::de::Error) -> Self {
        let at = match e.span() {
            Some(span) => {
                let before = &text[..span.start.min(text.len())];
                let line = before.matches('\n').count() + 1;
                let col = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
                format!("{origin}: line {line}, column {col}")
            }
            None => origin.to_string(),
        };
        Error::invalid(at, format!("{what}: {}", suggest(e.message().trim())))
    }
}

/// Rewrites serde's "unknown field `x`, expected one of `a`, `b`" with the nearest name.
fn suggest(message: &str) -> String {
    let Some(rest) = message.strip_prefix("unknown field `") else {
        return message.to_string();
    };
    let Some((unknown, expected)) = rest.split_once('`') else {
        return message.to_string();
    };
    let valid: Vec<&str> = expected.split('`').skip(1).step_by(2).collect();
    match valid.iter().min_by_key(|v| edit_distance(unknown, v)) {
        Some(best) if edit_distance(unknown, best) <= unknown.len().max(2) / 2 + 1 => {
            format!(
                "unknown key `{unknown}`; did you mean `{best}`? (valid keys: {})",
                valid.join(", ")
            )
        }
        _ => format!("unknown key `{unknown}` (valid keys: {})", valid.join(", ")),
    }
}

/// Levenshtein distance.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + (ca != cb) as usize).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}
