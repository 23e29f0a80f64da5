"""measure.Pool against a plain list of rows: the same live rows and the same top priorities
after any sequence of pushes and pops."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.engine.measure import Pool

N_INPUTS = 3


def _rows(rng, ids):
    """Rows whose depth is a unique id; weights, credit and gains from small sets, so
    that equal priorities are common (or, one push in two, weights all different)."""
    m = ids.size
    weight = rng.choice([0.25, 0.5, 1.0], m) if rng.random() < 0.5 else rng.random(m)
    safe = weight * rng.choice([0.0, 0.25, 0.5], m)
    unsafe = np.where(rng.random(m) < 0.2, weight - safe + rng.choice([0.0, 0.125], m), 0.0)
    return {
        "lo": rng.random((m, N_INPUTS)), "hi": rng.random((m, N_INPUTS)) + 1.0,
        "weight": weight, "safe": safe, "unsafe": unsafe, "gain": rng.choice([0.5, 1.0], m),
        "depth": ids, "sc": rng.normal(size=(m, N_INPUTS)), "sk": rng.normal(size=m),
        "uc": rng.normal(size=(m, N_INPUTS)), "uk": rng.normal(size=m), "pair": ids // 2,
    }  # fmt: skip


def _priority(row) -> float:
    return max(row["weight"] - row["safe"] - row["unsafe"], 0.0) * row["gain"]


def _same_rows(arrays: dict[str, np.ndarray], model: dict[int, dict]) -> None:
    """``arrays`` (a pop's result, or the pool's live rows) holds exactly the model's rows
    of the ids in its ``depth`` column, each once."""
    ids = arrays["depth"].tolist()
    assert len(ids) == len(set(ids))
    for name in Pool.FIELDS:
        want = np.array([model[i][name] for i in ids]).reshape(arrays[name].shape)
        np.testing.assert_array_equal(arrays[name], want)


def _check(pool: Pool, model: dict[int, dict]) -> None:
    assert len(pool) == len(model)
    assert sorted(pool.depth.tolist()) == sorted(model)
    _same_rows({name: getattr(pool, name) for name in Pool.FIELDS}, model)
    np.testing.assert_array_equal(pool.priority, pool.open * pool.gain)
    assert pool.top() == (max(map(_priority, model.values())) if model else -1.0)


@pytest.mark.parametrize("seed", range(6))
def test_random_pushes_and_pops_against_a_plain_list(seed):
    rng = np.random.default_rng(seed)
    pool, model, next_id = Pool(N_INPUTS), {}, 0
    for _ in range(120):
        if rng.random() < 0.55:
            m = int(rng.choice([0, 1, 2, 7, 40, 300]))
            rows = _rows(rng, np.arange(next_id, next_id + m))
            next_id += m
            pool.push(**rows)
            for r in range(m):
                model[int(rows["depth"][r])] = {name: rows[name][r] for name in Pool.FIELDS}
        else:
            k = int(rng.choice([0, 1, 3, 50, 400, 10_000]))
            out = pool.pop(k)
            got = out["depth"].tolist()
            assert len(got) == min(k, len(model))
            _same_rows(out, model)
            best = sorted(map(_priority, model.values()), reverse=True)[: len(got)]
            assert sorted((_priority(model[i]) for i in got), reverse=True) == best
            for i in got:
                del model[i]
        _check(pool, model)


def test_the_choice_among_equal_priorities_is_fixed():
    def run():
        rng = np.random.default_rng(11)
        pool, popped = Pool(N_INPUTS), []
        for step in range(30):
            pool.push(**_rows(rng, np.arange(100 * step, 100 * step + 100)))
            popped.append(pool.pop(60)["depth"].tolist())
        return popped

    assert run() == run()


def test_popped_rows_are_copies():
    rng = np.random.default_rng(0)
    pool = Pool(N_INPUTS)
    pool.push(**_rows(rng, np.arange(10)))
    out = pool.pop(4)
    kept = pool.lo.copy()
    out["lo"][:] = -1.0
    pool.push(**_rows(rng, np.arange(10, 20)))
    np.testing.assert_array_equal(pool.lo[:6], kept)


def test_top_after_a_pop_is_the_best_left():
    """Many pools of distinct priorities, one pop each: the best priority left is top()."""
    rng = np.random.default_rng(5)
    for _ in range(600):
        n = int(rng.integers(2, 2000))
        pool = Pool(N_INPUTS)
        rows = _rows(rng, np.arange(n))
        rows["weight"], rows["safe"], rows["unsafe"] = rng.random(n), np.zeros(n), np.zeros(n)
        pool.push(**rows)
        out = pool.pop(int(rng.integers(1, n)))
        assert pool.top() == pool.priority.max()
        assert (out["weight"] * out["gain"]).min() >= pool.top()
