"""sef.load: runs and exported models, their tables on every cell, and `sef eval`'s figures."""

import numpy as np
import pytest

import sef
from conftest import REPO, cli

MODEL = REPO / "models" / "env2-five-rooms-z"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A short run of each method on map 2, trained through the CLI."""
    root = tmp_path_factory.mktemp("runs")
    for method in ["independent", "compound", "oracle", "z"]:
        cli("train", "--quiet", "--map", "configs/maps/map2.toml", "--method", method, "--iterations", 5,
            "--out", root / method)
    return root


@pytest.mark.parametrize("method", ["independent", "compound", "oracle", "z"])
def test_tables_on_every_cell(runs, method):
    run = sef.load(runs / method)
    m = run.map
    assert (run.method, run.iteration, run.resumable) == (method, 5, True)
    for k in range(run.n_tasks):
        pi = run.policy(k)
        assert pi.shape == (m.n_cells, 8) and pi.dtype == np.float32
        np.testing.assert_allclose(pi.sum(axis=1), 1.0, atol=1e-5)
        assert (pi >= 0).all()
        v = run.value(k)
        assert v.shape == (m.n_cells,) and v.dtype == np.float32 and np.isfinite(v).all()
    if method == "z":
        z = run.z_share(0, 3)
        assert z.shape == (m.n_cells,) and z.dtype == np.float32 and ((z >= 0) & (z <= 1)).all()
        np.testing.assert_array_equal(z, run.z_share(3, 0))
        # The Z maps the run recorded at iteration 1 came from other parameters; the
        # columns are there.
        assert set(run.zmaps) == {"iteration", "task_i", "task_j", "x", "y", "z_share"}
    else:
        with pytest.raises(ValueError, match="has no sharing network Z"):
            run.z_share(0, 1)
    assert len(run.curves["task"]) == 5 * 4


def test_the_maps_arrays():
    run = sef.load(MODEL)
    m = run.map
    assert (run.resumable, m.name, m.n_tasks) == (False, "map2", 4)
    assert run.grid.shape == run.regions.shape == m.cell_index.shape == (m.height, m.width)
    assert run.distances.shape == (4, m.n_cells)
    walls = run.grid == "#"
    assert (walls == (m.cell_index < 0)).all() and (walls == (run.regions == "#")).all()
    for k, g in enumerate(m.goals):
        x, y = m.cells[g]
        assert run.grid[y, x] == str(k) and run.distances[k, g] == 0
    assert set(np.unique(run.regions)) == set(m.sharing) | {"#"}


def eval_table(*args):
    """`sef eval`'s table rows as lists of strings."""
    lines = cli("eval", *args).stdout.strip().splitlines()
    assert lines[1] == "task,episodes,success_rate,redundant_steps,return"
    return [line.split(",") for line in lines[2:]]


def formatted(figures):
    cols = ["task", "episodes", "success_rate", "redundant_steps", "return"]
    return [
        [str(figures["task"][i]), str(figures["episodes"][i])] + [f"{figures[c][i]:.4f}" for c in cols[2:]]
        for i in range(len(figures["task"]))
    ]


@pytest.mark.parametrize(
    "cli_args, kwargs",
    [
        (["--episodes", 40, "--seed", 3], dict(episodes=40, seed=3)),
        (["--greedy", "--every-cell"], dict(greedy=True, every_cell=True)),
        ([], {}),
    ],
)
def test_evaluate_equals_sef_eval(runs, cli_args, kwargs):
    for path in [MODEL, runs / "z", runs / "compound"]:
        assert formatted(sef.load(path).evaluate(**kwargs)) == eval_table("--checkpoint", path, *cli_args)
