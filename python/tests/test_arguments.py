"""Every argument is checked before anything is done, and a refusal names the argument,
what was given and what was expected: a wrong type as `sef.InvalidTypeError` (an
`InvalidInputError` and a `TypeError`), a bad value as `InvalidInputError`; nothing is left
on disk by a refused call. Valid forms that were refused before (numpy seeds, arrays of
starts, strided actions) are accepted."""

import numpy as np
import pytest

import sef
from conftest import REPO

M = REPO / "configs" / "maps" / "map1.toml"
MODEL = "env2-five-rooms-z"


def refused(call, message, exc=sef.InvalidTypeError):
    """`call` raises `exc`, an InvalidInputError, whose message starts with `message`."""
    with pytest.raises(exc) as info:
        call()
    assert isinstance(info.value, sef.InvalidInputError)
    assert str(info.value).startswith(message), str(info.value)
    return str(info.value)


@pytest.fixture(scope="module")
def run():
    return sef.load(MODEL)


@pytest.fixture
def env():
    e = sef.GridWorld(M)
    e.reset(seed=0)
    return e


def test_the_invalid_type_error_is_both_a_value_and_a_type_error():
    assert issubclass(sef.InvalidTypeError, sef.InvalidInputError)
    assert issubclass(sef.InvalidTypeError, ValueError) and issubclass(sef.InvalidTypeError, TypeError)


PATH = "a path (str or os.PathLike)"
MAP = f"a sef.Map, a shipped map's name (sef.maps.NAMES) or {PATH}"


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: sef.Map(None), f"path: expected {MAP}, got None"),
        (lambda: sef.Map(3), f"path: expected {MAP}, got int 3"),
        (lambda: sef.GridWorld(1, task=0), f"map: expected {MAP}, got int 1"),
        (lambda: sef.VectorGridWorld(1.5), f"map: expected {MAP}, got float 1.5"),
        (lambda: sef.replay(None, 0, 5, [0]), f"map: expected {MAP}, got None"),
        (lambda: sef.train(map=3), f"map: expected a shipped map's name (sef.maps.NAMES) or {PATH}, got int 3"),
        (lambda: sef.train(out=3), f"out: expected {PATH}, got int 3"),
        (lambda: sef.train(config=[1]), f"config: expected a TOML file's path (str or os.PathLike) or a dict"),
        (lambda: sef.load(None), f"path: expected a shipped model's name (sef.models.NAMES) or {PATH}, got None"),
        (lambda: sef.resume(None), f"path: expected {PATH}, got None"),
        (lambda: sef.Map.parse(3), "text: expected a map file's text (str), got int 3"),
        (lambda: sef.Map.parse("x", origin=5), "origin: expected a str"),
        (lambda: sef.Map.paper(3), "map name: expected a str, one of map1"),
        (lambda: sef.train(method=1), "method: expected a str, one of `independent`, `compound`, `oracle`, `z`, got int 1"),
        (lambda: sef.train(backend=1), "backend: expected a str, one of `flex`"),
        (lambda: sef.load(MODEL, backend=1), "backend: expected a str, one of `flex`"),
        (lambda: sef.GridWorld(M, starts=3), "starts: expected a str, `seeded` or `table`, got int 3"),
        (lambda: sef.train(force="yes"), "force: expected True or False, got str 'yes'"),
        (lambda: sef.VectorGridWorld(M, copies=2.0), "copies: expected a whole number, got float 2.0"),
        (lambda: sef.VectorGridWorld(M, copies="2"), "copies: expected a whole number, got str '2'"),
        (lambda: sef.GridWorld(M, step_reward="x"), "step_reward: expected a number, got str 'x'"),
    ],
)
def test_wrong_types_name_the_argument(call, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    refused(call, message)
    assert list(tmp_path.iterdir()) == []


def test_flags_of_a_run_name_the_argument(run):
    refused(lambda: run.evaluate(2, greedy=1), "greedy: expected True or False, got int 1")
    refused(lambda: run.evaluate(2, every_cell="yes"), "every_cell: expected True or False, got str 'yes'")
    # numpy's bools are bools.
    assert run.evaluate(2, greedy=np.True_)["episodes"].tolist() == [2] * run.n_tasks


BOOL = "expected a whole number (not a bool), got bool True"


def test_bools_are_no_numbers(env, run, tmp_path):
    refused(lambda: sef.GridWorld(M, task=True), f"task: {BOOL}")
    refused(lambda: sef.GridWorld(M, max_steps=True), f"max_steps: {BOOL}")
    refused(lambda: sef.GridWorld(M, step_reward=True), "step_reward: expected a number, got bool True")
    refused(lambda: env.reset(options={"start": True}), "start: expected a free cell's index or its (x, y), got bool")
    refused(lambda: env.step(True), f"action: {BOOL}")
    refused(lambda: sef.train(rollouts=True, out=tmp_path / "o"), f"rollouts: {BOOL}")
    refused(lambda: run.policy(True), f"task: {BOOL}")
    refused(lambda: run.evaluate(True), f"episodes: {BOOL}")
    refused(lambda: sef.VectorGridWorld(M, copies=True), f"copies: {BOOL}")
    refused(lambda: sef.house(2, True), f"house tasks: {BOOL}")
    refused(lambda: sef.replay(M, 0, True, [0]), "start: expected a free cell's index or its (x, y), got bool True")
    refused(lambda: sef.replay(M, 0, 5, [True]), f"action: {BOOL}")
    refused(lambda: sef.resume(tmp_path / "o", iterations=True), f"iterations: {BOOL}")
    refused(lambda: env.reset(seed=True), f"seed: {BOOL}")
    assert not (tmp_path / "o").exists()
    # numpy's integers stay whole numbers.
    assert sef.GridWorld(M, task=np.int64(1)).task == 1
    assert env.step(np.uint8(0))[0] >= 0


def test_seeds_are_checked_as_every_seed(env):
    refused(lambda: env.reset(seed=-1), "seed: expected a whole number of at least 0, got -1", sef.InvalidInputError)
    refused(lambda: env.reset(seed=2**64), "seed: expected a whole number of at most 18446744073709551615",
            sef.InvalidInputError)
    refused(lambda: env.reset(seed=1.5), "seed: expected a whole number, got float 1.5")
    refused(lambda: env.reset(seed="1"), "seed: expected a whole number, got str '1'")
    # numpy's unsigned integers are seeds, the same as Python's ints.
    assert env.reset(seed=np.uint64(5)) == env.reset(seed=5)
    assert env.reset(seed=2**64 - 1)[0] >= 0


def test_vector_seeds_starts_and_actions_as_arrays():
    v = sef.VectorGridWorld(M, copies=2)
    n = v.num_envs
    seeds = list(range(1, n + 1))
    assert v.reset(seed=np.array(seeds))[0].tolist() == v.reset(seed=seeds)[0].tolist()
    refused(lambda: v.reset(seed=np.zeros((2, 2), np.int64)), "seed: expected None, a whole number or one per")
    refused(lambda: v.reset(seed=1.5), "seed: expected None, a whole number or one per environment")
    refused(lambda: v.reset(seed=-1), "seed: expected a whole number of at least 0, got -1", sef.InvalidInputError)
    xy = v.map.cells[:n]
    by_array, _ = v.reset(options={"start": xy})
    by_tuples, _ = v.reset(options={"start": [tuple(int(c) for c in p) for p in xy]})
    assert by_array.tolist() == by_tuples.tolist() == list(range(n))
    # A strided int64 array is taken as it is.
    wide = np.arange(2 * n, dtype=np.int64) % 8
    v.reset(seed=0)
    strided = v.step(wide[::2])
    v.reset(seed=0)
    assert strided[0].tolist() == v.step(np.ascontiguousarray(wide[::2]))[0].tolist()
    refused(lambda: v.step(np.full(n, 2**63, np.uint64)), "actions: expected 0..7, got 9223372036854775808",
            sef.InvalidInputError)


def test_config_dicts_name_the_key(tmp_path):
    out = tmp_path / "o"
    refused(lambda: sef.train(config={"gamma": "x"}, out=out), "config[\"gamma\"]: expected a number, got str 'x'")
    refused(lambda: sef.train(config={"hidden": [1.5]}, out=out),
            "config[\"hidden\"][0]: expected a whole number of at least 0, got float 1.5")
    refused(lambda: sef.train(config={"hidden": 5}, out=out), "config[\"hidden\"]: expected a list, got int 5")
    refused(lambda: sef.train(config={"seed": -1}, out=out),
            "config[\"seed\"]: expected a whole number of at least 0, got int -1", sef.InvalidInputError)
    refused(lambda: sef.train(config={"rollouts": object()}, out=out), "config[\"rollouts\"]: expected a config value")
    refused(lambda: sef.GridWorld(M, config={"max_steps": True}), "config[\"max_steps\"]: expected a whole number")
    assert not out.exists()


@pytest.mark.parametrize("progress", [lambda: 0, lambda a, b: 0, int])
def test_a_progress_callable_of_the_wrong_arity_is_refused_up_front(progress, tmp_path):
    out = tmp_path / "o"
    refused(lambda: sef.train(map=M, iterations=1, progress=progress, out=out), "progress: expected a callable",
            sef.InvalidInputError)
    assert not out.exists()
    refused(lambda: sef.resume(out, progress=progress), "progress: expected a callable", sef.InvalidInputError)


def test_replay_refuses_actions_after_the_end():
    m = sef.Map(M)
    goal = int(m.goals[0])
    gx, gy = (int(c) for c in m.cells[goal])
    # A start beside the goal, and the action onto it.
    a, (dx, dy) = next((a, d) for a, d in enumerate(sef.ACTIONS) if m.cell_index[gy - d[1], gx - d[0]] >= 0)
    start = (gx - dx, gy - dy)
    assert sef.replay(M, 0, start, [a])["terminated"]
    message = refused(lambda: sef.replay(M, 0, start, [a, a, a]), "actions: the episode ended after 1 of the 3",
                      sef.InvalidInputError)
    assert "at the task's goal" in message
    message = refused(lambda: sef.replay(M, 0, 5, [0, 0, 0], max_steps=2),
                      "actions: the episode ended after 2 of the 3 actions", sef.InvalidInputError)
    assert "max_steps = 2" in message
    assert len(sef.replay(M, 0, 5, [0, 0], max_steps=2)["actions"]) == 2
    # A start as a numpy (x, y), as a list.
    x, y = m.cells[5]
    assert sef.replay(M, 0, np.array([x, y]), [0])["states"][0] == 5
    refused(lambda: sef.replay(M, 0, np.zeros((2, 2), np.int64), [0]), "start: expected a free cell's index")


def test_every_cell_and_episodes_are_exclusive(run):
    message = refused(lambda: run.evaluate(2, every_cell=True), "episodes: episodes=2 with every_cell=True",
                      sef.InvalidInputError)
    assert "not both" in message


def test_ranges_are_the_real_ones():
    assert "2..=200" in refused(lambda: sef.house(-1, 1), "house side: expected 2..=200 cells, got -1",
                                sef.InvalidInputError)
    refused(lambda: sef.house(20, -1), "house tasks: expected 1..=4 tasks", sef.InvalidInputError)
    refused(lambda: sef.GridWorld(M, task=-1), "task: map", sef.InvalidInputError)
    env = sef.GridWorld(M)
    env.reset(seed=0)
    refused(lambda: env.step(-1), "action: expected 0..7, got -1", sef.InvalidInputError)
    refused(lambda: env.step(10**30), "action: expected 0..7, got 1000000000000000000000000000000",
            sef.InvalidInputError)


def test_a_final_probes_findings(tmp_path):
    out = tmp_path / "r"
    # A training seed is what its TOML config holds, and the message says so.
    refused(lambda: sef.train(map=M, iterations=1, seed=2**63, out=out), "seed: expected a whole number of at most "
            "9223372036854775807", exc=sef.InvalidInputError)
    assert not out.exists()
    # Names are said in sef's words, not serde's.
    message = refused(lambda: sef.train(map=M, method="zz", out=out), "method: expected one of", sef.InvalidInputError)
    assert "variant" not in message and "'zz'" in message
    # threads=0 says what was given.
    refused(lambda: sef.train(map=M, iterations=1, threads=0, out=out), "threads: expected a whole number of at "
            "least 1, got 0", exc=sef.InvalidInputError)
    assert not out.exists()
    # numpy's bools are flags for progress too.
    run = sef.train(map=M, rollouts=2, iterations=1, seed=2**63 - 1, out=out, progress=np.bool_(False))
    assert run.iteration == 1
