"""The Gymnasium environments: the env checker on every map, and the dynamics, rewards,
action limit and starts of the Rust engine, which steps them."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sef
from conftest import MAPS, REPO, cli

MAP2 = REPO / "configs" / "maps" / "map2.toml"


@pytest.fixture(scope="module")
def house():
    """A generated house (`sef map house 20 4`), as the CLI prints it."""
    text = sef.house(20, 4)
    assert text == cli("map", "house", 20, 4).stdout
    return sef.Map.parse(text, "house20x20-4")


@pytest.mark.parametrize("path", MAPS, ids=lambda p: p.stem)
def test_env_checker_on_every_paper_map(path):
    n_tasks = sef.Map(path).n_tasks
    for task in range(n_tasks):
        check_env(gymnasium.make("sef/GridWorld-v0", map=path, task=task).unwrapped)


def test_env_checker_on_a_generated_house(house):
    for task in range(house.n_tasks):
        check_env(gymnasium.make("sef/GridWorld-v0", map=house, task=task).unwrapped)


def test_gymnasium_make_after_import():
    env = gymnasium.make("sef/GridWorld-v0", map=str(MAP2), task=2)
    check_env(env.unwrapped)
    assert env.unwrapped.task == 2
    obs, info = env.reset(seed=4)
    assert env.observation_space.contains(obs)


def test_spaces_and_info_follow_the_map():
    env = sef.GridWorld(MAP2, task=1)
    m = env.map
    assert env.observation_space == gymnasium.spaces.Discrete(m.n_cells)
    assert env.action_space == gymnasium.spaces.Discrete(8)
    for seed in range(20):
        cell, info = env.reset(seed=seed)
        assert info["position"] == tuple(m.cells[cell])
        assert info["distance"] == m.distances[1, cell]


def test_actions_in_sef_order():
    # up, up-left, left, down-left, down, down-right, right, up-right; y down the rows.
    assert sef.ACTIONS == [(0, -1), (-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1)]
    env = sef.GridWorld(MAP2, task=0)
    m = env.map
    # A cell with free cells all around.
    free = m.cell_index >= 0
    for cell, (x, y) in enumerate(m.cells):
        if free[y - 1 : y + 2, x - 1 : x + 2].all():
            break
    for a, (dx, dy) in enumerate(sef.ACTIONS):
        env.reset(options={"start": cell})
        nxt, *_ = env.step(a)
        assert tuple(m.cells[nxt]) == (x + dx, y + dy)


def episode(env, seed, actions):
    """Steps `actions` from reset(seed) until the episode ends."""
    cell, _ = env.reset(seed=seed)
    states, rewards = [cell], []
    for a in actions:
        cell, r, terminated, truncated, _ = env.step(a)
        states.append(cell)
        rewards.append(r)
        if terminated or truncated:
            return states, rewards, terminated, truncated
    raise AssertionError("the episode did not end")


@pytest.mark.parametrize("max_steps", [50, 7])
def test_dynamics_equal_the_engine(max_steps):
    rng = np.random.default_rng(0)
    maps = [sef.Map(p) for p in MAPS]
    ended = {True: 0, False: 0}
    for m in maps:
        for task in range(m.n_tasks):
            env = sef.GridWorld(m, task=task, max_steps=max_steps, step_reward=-0.02, goal_reward=2.0)
            for seed in range(15):
                actions = rng.integers(0, 8, size=max_steps).tolist()
                states, rewards, terminated, truncated = episode(env, seed, actions)
                # The actions the episode took (replay refuses any after its end).
                taken = actions[: len(rewards)]
                ref = sef.replay(m, task, states[0], taken, max_steps=max_steps, step_reward=-0.02, goal_reward=2.0)
                assert states == ref["states"].tolist()
                np.testing.assert_array_equal(np.float32(rewards), ref["rewards"])
                assert terminated == ref["terminated"]
                assert truncated == (not terminated)
                assert len(rewards) <= max_steps
                ended[terminated] += 1
    assert ended[False] > 0


def test_the_goal_ends_the_episode_with_its_reward():
    env = sef.GridWorld(MAP2, task=3)
    m = env.map
    goal = m.goals[3]
    gx, gy = m.cells[goal]
    for a, (dx, dy) in enumerate(sef.ACTIONS):
        start = m.cell_index[gy - dy, gx - dx]
        if start >= 0:
            env.reset(options={"start": (gx - dx, gy - dy)})
            cell, reward, terminated, truncated, info = env.step(a)
            assert (cell, reward, terminated, truncated, info["distance"]) == (goal, 1.0, True, False, 0)
            with pytest.raises(ValueError, match="call reset"):
                env.step(0)
            return
    raise AssertionError("no free cell next to the goal")


def test_reset_with_a_seed_is_reproducible():
    env = sef.GridWorld(MAP2, task=0)
    first = [env.reset(seed=11)[0]] + [env.reset()[0] for _ in range(30)]
    again = [env.reset(seed=11)[0]] + [env.reset()[0] for _ in range(30)]
    assert first == again
    assert len(set(first)) > 10
    assert [env.reset(seed=12)[0]] + [env.reset()[0] for _ in range(30)] != first


def test_every_task_starts_where_the_others_do():
    """Training starts every task's episode e from the same cell, and so do the tasks'
    environments of one seed, and MultiTaskGridWorld's sub-environments."""
    envs = [sef.GridWorld(MAP2, task=k) for k in range(4)]
    starts = [[env.reset(seed=5)[0]] + [env.reset()[0] for _ in range(20)] for env in envs]
    assert all(s == starts[0] for s in starts)
    vec = sef.MultiTaskGridWorld(MAP2)
    obs, _ = vec.reset(seed=5)
    assert obs.tolist() == [starts[0][0]] * 4
    for _ in range(200):
        obs, rewards, terminated, truncated, _ = vec.step(vec.action_space.sample())
        assert obs.shape == rewards.shape == terminated.shape == (4,)


def test_table_starts_follow_the_start_table():
    """With starts="table", episode e of iteration i starts at entry e of list i % 2000 of
    the map's table (iteration 1 first), E = rollouts episodes per iteration."""
    env = sef.GridWorld(MAP2, task=0, starts="table", rollouts=3)
    m = env.map
    lists = [
        line.split()
        for line in (REPO / "configs" / "starts" / "map2.txt").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    expected = []
    for it in (1, 2, 3):
        for pair in lists[it % len(lists)][:3]:
            x, y = map(int, pair.split(","))
            expected.append(int(m.cell_index[y, x]))
    got = [env.reset(seed=0)[0]] + [env.reset()[0] for _ in range(8)]
    assert got == expected


def test_render_ansi():
    env = sef.GridWorld(MAP2, task=0, render_mode="ansi")
    cell, info = env.reset(seed=0)
    text = env.render()
    x, y = info["position"]
    assert text.splitlines()[y][x] == "A"
    assert len(text.splitlines()) == env.map.height
