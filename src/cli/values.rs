//! Value parsers of the flags several commands share.

use std::ffi::OsStr;
use std::path::PathBuf;

use clap::builder::{OsStringValueParser, PathBufValueParser, TypedValueParser};

/// A count flag's value: a whole number of at least 1.
pub fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        Ok(_) => Err("must be at least 1".into()),
        Err(e) => Err(e.to_string()),
    }
}

/// A path argument: not empty (as clap's own path parser), and UTF-8: runs record their
/// paths in TOML files, which hold only UTF-8 text, so a path that is not would fail
/// half-way through the command.
#[derive(Clone, Copy, Debug)]
pub struct Utf8Path;

impl TypedValueParser for Utf8Path {
    type Value = PathBuf;

    fn parse_ref(&self, cmd: &clap::Command, arg: Option<&clap::Arg>, value: &OsStr) -> Result<PathBuf, clap::Error> {
        let path = PathBufValueParser::new().parse_ref(cmd, arg, value)?;
        OsStringValueParser::new()
            .try_map(|s| {
                s.into_string()
                    .map_err(|_| "not UTF-8; sef writes its paths into TOML files, which hold only UTF-8 text")
            })
            .parse_ref(cmd, arg, value)?;
        Ok(path)
    }
}
