"""Every refusal is an exception with the CLI's message, never a crash."""

import subprocess
import time

import pytest

import sef
from conftest import REPO, cli_error, sef_binary

MAP2 = "configs/maps/map2.toml"


def refused(exc, call, *cli_args):
    """`call` raises `exc` with the message of `sef CLI_ARGS`'s refusal (if given)."""
    with pytest.raises(exc) as info:
        call()
    assert isinstance(info.value, sef.SefError)
    if cli_args:
        assert str(info.value) == cli_error(*cli_args)
    return str(info.value)


def test_training_refusals_match_the_cli(in_repo, tmp_path):
    out = tmp_path / "r"
    refused(FileNotFoundError, lambda: sef.train(map="nope.toml", out=out), "train", "--map", "nope.toml", "--out", out)
    refused(ValueError, lambda: sef.train(map=MAP2, rollouts=0, out=out), "train", "--map", MAP2, "--rollouts", 0,
            "--out", out)
    refused(ValueError, lambda: sef.train(map=MAP2, iterations=0, out=out), "train", "--map", MAP2, "--iterations",
            0, "--out", out)
    house = tmp_path / "house.toml"
    house.write_text(sef.house(20, 1))
    refused(ValueError, lambda: sef.train(map=house, method="z", out=out), "train", "--map", house, "--method", "z",
            "--out", out)
    regions = tmp_path / "regions.toml"
    regions.write_text('method = "oracle"\noracle = "regions"\n')
    refused(ValueError, lambda: sef.train(map=house, config=regions, out=out), "train", "--map", house, "--config",
            regions, "--out", out)
    bad = tmp_path / "bad.toml"
    bad.write_text("rollout = 3\n")
    message = refused(ValueError, lambda: sef.train(config=bad, out=out), "train", "--config", bad, "--out", out)
    assert "did you mean `rollouts`" in message
    sef.train(map=MAP2, iterations=1, out=out)
    refused(ValueError, lambda: sef.train(map=MAP2, iterations=1, out=out), "train", "--map", MAP2, "--iterations",
            1, "--out", out)
    # force moves the run aside, as --force does, and says where.
    with pytest.warns(UserWarning, match="moved the run in"):
        sef.train(map=MAP2, iterations=1, out=out, force=True)


def test_bad_arguments(in_repo, tmp_path):
    out = tmp_path / "r"
    assert "did you mean `rollouts`" in refused(ValueError, lambda: sef.train(config={"rollout": 3}, out=out))
    refused(ValueError, lambda: sef.train(config={"rollouts": "eight"}, out=out))
    refused(ValueError, lambda: sef.train(method="best", out=out))
    refused(ValueError, lambda: sef.train(backend="tpu", out=out))
    refused(ValueError, lambda: sef.train(seed=-1, out=out))
    assert "rollouts: expected a whole number of at least 1, got -2" in refused(
        ValueError, lambda: sef.train(rollouts=-2, out=out)
    )
    refused(ValueError, lambda: sef.train(rollouts=2**70, out=out))
    refused(ValueError, lambda: sef.train(config={"seed": 2**70}, out=out))
    refused(ValueError, lambda: sef.train(threads=0, out=out))
    refused(ValueError, lambda: sef.train(map="", out=out))
    refused(ValueError, lambda: sef.train(map=b"\xff.toml", out=out))
    with pytest.raises(TypeError):
        sef.train(rollouts="eight", out=out)
    with pytest.raises(TypeError):
        sef.train(config={"rollouts": object()}, out=out)
    assert not out.exists()


def test_loading_refusals(tmp_path):
    refused(ValueError, lambda: sef.load(tmp_path), "eval", "--checkpoint", tmp_path)
    refused(sef.MissingFileError, lambda: sef.resume(tmp_path / "none"))
    assert str(tmp_path / "none") in refused(FileNotFoundError, lambda: sef.load(tmp_path / "none"))
    run = sef.load(REPO / "models" / "env2-five-rooms-z")
    refused(ValueError, lambda: run.policy(4))
    refused(ValueError, lambda: run.value(-1))
    refused(ValueError, lambda: run.z_share(1, 1))
    refused(ValueError, lambda: run.evaluate(episodes=0))
    (tmp_path / "meta.json").write_text("{not json")
    assert "corrupt checkpoint metadata" in refused(ValueError, lambda: sef.load(tmp_path))


def test_map_and_environment_refusals(tmp_path):
    refused(FileNotFoundError, lambda: sef.Map(tmp_path / "none.toml"))
    refused(ValueError, lambda: sef.Map.parse('name = "x"\ngrid = """\n###\n#.#\n###\n"""\n'))
    refused(ValueError, lambda: sef.house(1, 2), "map", "house", 1, 2)
    refused(ValueError, lambda: sef.house(20, 11), "map", "house", 20, 11)
    path = REPO / MAP2
    refused(ValueError, lambda: sef.GridWorld(path, task=4))
    refused(ValueError, lambda: sef.GridWorld(path, max_steps=0))
    refused(ValueError, lambda: sef.GridWorld(path, starts="random"))
    refused(ValueError, lambda: sef.GridWorld(path, starts="table", rollouts=25))
    refused(ValueError, lambda: sef.GridWorld(path, render_mode="human"))
    env = sef.GridWorld(path)
    refused(ValueError, lambda: env.step(0))
    env.reset(seed=0)
    refused(ValueError, lambda: env.step(8))
    refused(ValueError, lambda: env.step(-1))
    refused(ValueError, lambda: env.reset(options={"start": 10**6}))
    refused(ValueError, lambda: env.reset(options={"start": (0, 0)}))
    refused(ValueError, lambda: sef.replay(path, 0, 0, [9]))
    # replay takes the (x, y) start that reset takes.
    m = env.map
    x, y = (int(v) for v in m.cells[5])
    assert sef.replay(path, 0, (x, y), [0])["states"][0] == 5
    with pytest.raises(TypeError, match=r"start: expected a free cell's index or its \(x, y\), got str 'a'"):
        env.reset(options={"start": "a"})
    assert "rollouts: not a setting" in refused(ValueError, lambda: sef.replay(path, 0, 0, [1], rollouts=3))
    assert "rollout: not a setting of this environment; expected one of config, max_steps" in refused(
        ValueError, lambda: sef.GridWorld(path, rollout=3)
    )
    refused(ValueError, lambda: sef.VectorGridWorld(path, 2, max_step=3))
    assert "actions: expected a sequence of actions" in refused(ValueError, lambda: sef.replay(path, 0, 0, "0123"))
    refused(ValueError, lambda: sef.replay(path, 0, 0, 5))
    assert "step_reward: expected a number" in refused(ValueError, lambda: sef.GridWorld(path, step_reward="x"))
    refused(ValueError, lambda: env.reset(options={"strat": 3}))
    refused(ValueError, lambda: env.reset(options=[("start", 3)]))
    refused(ValueError, lambda: env.reset(options={"start": (1, 2, 3)}))


def test_a_folder_another_process_trains_is_busy(in_repo, tmp_path):
    out = tmp_path / "r"
    other = subprocess.Popen(
        [str(sef_binary()), "train", "--quiet", "--map", MAP2, "--iterations", "100000", "--out", str(out)], cwd=REPO
    )
    try:
        deadline = time.monotonic() + 60
        while not (out / "config.toml").exists():
            assert time.monotonic() < deadline and other.poll() is None
            time.sleep(0.05)
        with pytest.raises(sef.BusyError, match="in use by another sef process"):
            sef.resume(out)
    finally:
        other.kill()
        other.wait()
