"""`sef.train` and `sef.resume` against every kind of folder sef writes: a folder of another
kind is refused with the CLI's message, before anything is written in it."""

import shutil
from pathlib import Path

import pytest

import sef
from conftest import REPO, cli, cli_error

MAP1 = "configs/maps/map1.toml"

KINDS = {
    "experiment": "an experiment",
    "report": "a report",
    "export": "a model export",
    "pictures": "pictures of maps or policies",
    "run/checkpoint": "a run's checkpoint",
    "foreign": "files sef did not write",
}


def snapshot(root: Path) -> dict:
    """Every path under `root` with its bytes (folders with None)."""
    return {p.relative_to(root): (None if p.is_dir() else p.read_bytes()) for p in sorted(root.rglob("*"))}


@pytest.fixture(scope="module")
def kinds(tmp_path_factory):
    """One folder of each kind sef writes, and one of other files, made by the CLI."""
    root = tmp_path_factory.mktemp("kinds")
    run = root / "run"
    cli("train", "--quiet", "--map", MAP1, "--rollouts", 2, "--iterations", 2, "--out", run)
    exp = root / "experiment.toml"
    exp.write_text(f'name = "kinds"\nmap = "{REPO / MAP1}"\nmethods = ["z"]\nrollouts = [2]\n'
                   "seeds = [1]\niterations = 2\n")
    cli("experiment", "--quiet", exp, "--out", root / "experiment")
    cli("report", run, "--out", root / "report")
    cli("export", "--checkpoint", run, "--out", root / "export")
    cli("show-policy", "--checkpoint", run, "--out", root / "pictures")
    (root / "foreign").mkdir()
    (root / "foreign" / "notes.txt").write_text("mine\n")
    return root


@pytest.mark.parametrize("folder", sorted(KINDS))
def test_train_and_resume_refuse_a_folder_of_another_kind(in_repo, kinds, tmp_path, folder):
    case = tmp_path / "case"
    shutil.copytree(kinds, case)
    out = case / folder
    before = snapshot(case)
    calls = [
        (lambda: sef.train(map=MAP1, rollouts=2, iterations=1, out=out),
         ("train", "--map", MAP1, "--rollouts", 2, "--iterations", 1, "--out", out)),
        (lambda: sef.train(map=MAP1, rollouts=2, iterations=1, out=out, force=True),
         ("train", "--map", MAP1, "--rollouts", 2, "--iterations", 1, "--out", out, "--force")),
        (lambda: sef.resume(out), ("train", "--resume", out)),
    ]
    for call, cli_args in calls:
        with pytest.raises(ValueError) as info:
            call()
        assert isinstance(info.value, sef.InvalidInputError)
        assert f"holds {KINDS[folder]}" in str(info.value)
        assert str(info.value) == cli_error(*cli_args)
        assert snapshot(case) == before


def test_train_refuses_a_new_folder_inside_an_experiment_or_a_checkpoint(in_repo, kinds, tmp_path):
    case = tmp_path / "case"
    shutil.copytree(kinds, case)
    before = snapshot(case)
    for outer in ["experiment", "run/checkpoint", "export", "experiment/z-e2-s1"]:
        with pytest.raises(sef.InvalidInputError, match="is inside"):
            sef.train(map=MAP1, rollouts=2, iterations=1, out=case / outer / "new")
    assert snapshot(case) == before
    # Beside them, in a plain folder, it trains; and a run resumes in its own folder.
    sef.train(map=MAP1, rollouts=2, iterations=1, out=case / "fresh")
    assert (case / "fresh" / ".sef-folder").read_text().endswith('kind = "run"\n')
    assert sef.resume(case / "run", iterations=3).iteration == 3
