"""Shared helpers: the repository, the `sef` binary the Python results are compared with,
and running it."""

import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
MAPS = sorted((REPO / "configs" / "maps").glob("*.toml"))


def sef_binary():
    """The CLI built from this tree: $SEF_BIN, else target/release/sef (what
    `cargo test --release` builds; scripts/test-all.sh runs it first)."""
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    path = Path(os.environ.get("SEF_BIN", target / "release" / "sef"))
    if not path.is_file():
        pytest.fail(f"no sef binary at {path}: run `cargo build --release` or set SEF_BIN", pytrace=False)
    return path


def cli(*args, check=True):
    """Runs `sef ARGS` in the repository (where the configs' relative paths point) and
    returns the finished process."""
    done = subprocess.run(
        [str(sef_binary()), *map(str, args)], cwd=REPO, capture_output=True, text=True, timeout=600
    )
    if check and done.returncode != 0:
        raise AssertionError(f"sef {' '.join(map(str, args))} failed:\n{done.stderr}")
    return done


def cli_error(*args):
    """The message of the CLI's refusal of ARGS (its `error: ...` line without the prefix)."""
    done = cli(*args, check=False)
    assert done.returncode == 1, done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert line.startswith("error: "), done.stderr
    return line[len("error: ") :]


@pytest.fixture
def in_repo(monkeypatch):
    """Runs the test in the repository, as `cli` runs the binary: relative paths agree."""
    monkeypatch.chdir(REPO)
    return REPO
