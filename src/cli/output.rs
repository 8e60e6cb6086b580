//! Printing that never panics: `println!` panics when standard output is a closed pipe or a
//! full disk, and `eprintln!` when standard error is closed. Commands write their output
//! with [`out!`] and [`outln!`], which return the failure as an error for [`super::exit`]
//! to turn into an exit status, and warn with [`warn!`], which drops a failed write: a
//! warning is not worth ending a command for.

use std::fmt;
use std::io::Write as _;

/// Writes to standard output (formatted as `print!`), flushed at once; a failed write is
/// an error.
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::cli::output::write(format_args!($($arg)*))
    };
}

/// [`out!`] with a newline, as `println!`.
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::cli::output::write(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// Writes one line to standard error (formatted as `eprintln!`), ignoring a failed write.
macro_rules! warn {
    ($($arg:tt)*) => {
        $crate::cli::output::warn(format_args!($($arg)*))
    };
}

/// What [`write`] calls standard output in its errors ("error: standard output: ...").
const STDOUT: &str = "standard output";

/// Marks an I/O error as standard output's, so [`broken_pipe`] tells it from a broken pipe
/// anywhere else; displays as the error it wraps.
#[derive(Debug)]
struct StdoutFailed(std::io::Error);

impl fmt::Display for StdoutFailed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for StdoutFailed {}

/// A failed write to standard output as the command's error.
pub fn stdout_failed(e: std::io::Error) -> sef::Error {
    sef::Error::Io {
        path: STDOUT.into(),
        source: std::io::Error::new(e.kind(), StdoutFailed(e)),
    }
}

/// Writes `args` to standard output and flushes it, so what was printed is out before the
/// command goes on (and a failure shows at the write that met it).
pub fn write(args: fmt::Arguments) -> sef::Result<()> {
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_fmt(args)
        .and_then(|()| stdout.flush())
        .map_err(stdout_failed)
}

/// Flushes standard output (what clap printed, say).
pub fn flush() -> sef::Result<()> {
    std::io::stdout().lock().flush().map_err(stdout_failed)
}

/// Writes one line to standard error, ignoring a failure.
pub fn warn(args: fmt::Arguments) {
    let _ = writeln!(std::io::stderr().lock(), "{args}");
}

/// Whether `e` is a write to standard output that met a closed pipe (`sef ... | head`).
pub fn broken_pipe(e: &sef::Error) -> bool {
    match e {
        sef::Error::Io { source, .. } => {
            source.kind() == std::io::ErrorKind::BrokenPipe
                && source.get_ref().is_some_and(|inner| inner.is::<StdoutFailed>())
        }
        _ => false,
    }
}
