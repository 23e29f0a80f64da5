"""Smoke runs of the research probes at tiny sizes, and their helpers' known answers."""

from __future__ import annotations

import runpy

import numpy as np
import pytest

from tests.conftest import REPO


def _main(name: str):
    return runpy.run_path(str(REPO / "research" / name))["main"]


def test_ik_oracle_solutions_reach_their_targets():
    import numpy as np

    from ivspec.envs.panda.kinematics import forward_kinematics_numpy

    def flange(q6):
        return forward_kinematics_numpy(np.radians(np.pad(q6, ((0, 0), (0, 1)))))[0]

    bench = runpy.run_path(str(REPO / "research" / "ik_oracle.py"))
    rng = np.random.default_rng(3)
    drawn = rng.uniform(-120.0, 120.0, size=(8, 6))
    target = flange(drawn)
    start = rng.uniform(-120.0, 120.0, size=(8, 6))
    goal, found = bench["nearest_solutions"](target, start)
    assert found.all()  # every target was drawn from a configuration within the limits
    assert np.all(np.abs(goal) <= 120.0)
    assert np.all(np.linalg.norm(flange(goal) - target, axis=1) < bench["IK_TOLERANCE"])


def test_ik_oracle_tiny(capsys):
    results = _main("ik_oracle.py")(["--episodes", "6"])
    assert len(results) == 1 + 5  # the planner and the dense-reward rows
    assert all(0.0 <= r["success_rate"] <= 1.0 for r in results.values())
    out = capsys.readouterr().out
    assert "nearest-IK joint-space oracle" in out and "softness=30" in out


@pytest.mark.parametrize(
    ("rule", "kind", "extra"),
    [
        ("target", "reference", []),
        ("nearer", "recipe", ["--progress-softness", "0.1", "--reference-weight", "2"]),
        ("nearer", "recipe", ["--rank", "margin", "--relative-target", "--ema", "0.9"]),
    ],
)
def test_learnability_probe_tiny(capsys, tmp_path, rule, kind, extra):
    args = [
        "--labels",
        kind,
        "--steps",
        "40",
        "--eval-every",
        "40",
        "--batch",
        "64",
        "--lr-end",
        "1e-4",
        "--reference",
        rule,
        *extra,
    ]
    exported = "--progress-softness" in extra
    if exported:
        args += ["--onnx", str(tmp_path / "probe.onnx")]
    rows = _main("learnability.py")(args)
    assert len(rows) == 1 and rows[0]["step"] == 40
    assert 0.0 <= rows[0]["greedy_success"] <= 1.0 and rows[0]["states"] == 256 * 600
    out = capsys.readouterr().out
    assert "9-64-64-12" in out and "batch 64" in out and "softness=30" in out
    assert f"rule='{rule}'" in out and f"kind='{kind}'" in out
    if exported:
        assert "progress_softness=0.1" in out and "reference_weight=2.0" in out
        assert (tmp_path / "probe.onnx").stat().st_size > 0
    if "--rank" in extra:
        assert "rank margin x1" in out and "target in joint 1's frame" in out
        assert "weights averaged at 0.9" in out and 0.0 <= rows[0]["ema_success"] <= 1.0
    else:
        assert "ema_success" not in rows[0]


def test_probe_refuses_to_export_a_network_with_other_inputs(tmp_path):
    with pytest.raises(SystemExit):
        _main("learnability.py")(["--relative-target", "--onnx", str(tmp_path / "p.onnx")])
    assert not (tmp_path / "p.onnx").exists()


def test_probe_refuses_an_average_that_never_moves():
    with pytest.raises(SystemExit):
        _main("learnability.py")(["--ema", "1"])


def test_probe_weight_average_known_answer():
    import torch

    update_average = runpy.run_path(str(REPO / "research" / "learnability.py"))["update_average"]
    average, live = torch.nn.Linear(2, 1), torch.nn.Linear(2, 1)
    torch.nn.init.zeros_(average.weight), torch.nn.init.zeros_(average.bias)
    torch.nn.init.ones_(live.weight), torch.nn.init.ones_(live.bias)
    update_average(average, live, 0.75)  # 0.75 * 0 + 0.25 * 1
    torch.testing.assert_close(average.weight, torch.full((1, 2), 0.25))
    update_average(average, live, 0.75)  # 0.75 * 0.25 + 0.25 * 1
    torch.testing.assert_close(average.bias, torch.tensor([0.4375]))
    torch.testing.assert_close(live.weight, torch.ones(1, 2))  # the live weights untouched


def test_probe_rank_losses():
    import torch

    rank_loss = runpy.run_path(str(REPO / "research" / "learnability.py"))["rank_loss"]
    labels = torch.tensor([[0.0, 1.0, 0.5]])
    # margin: max(Q_a + 0.2 [a != 1]) - Q_1 = max(0.2, 0.4, 0.9 + 0.2) - 0.4 = 0.7
    values = torch.tensor([[0.0, 0.4, 0.9]])
    torch.testing.assert_close(rank_loss(values, labels, "margin", 0.2), torch.tensor(0.7))
    # ce is smallest when the values rank the actions as the labels do
    good = rank_loss(labels.clone(), labels, "ce", 0.1)
    assert good < rank_loss(values, labels, "ce", 0.1)


def test_flange_potential_is_the_distance_or_its_smooth_form():
    flange_potential = runpy.run_path(str(REPO / "research" / "probes.py"))["flange_potential"]
    d = np.array([0.0, 0.03, 0.5, 2.0])
    np.testing.assert_array_equal(flange_potential(d), d)
    smooth = flange_potential(d, 0.1)
    assert smooth[0] == 0.0 and np.all(np.diff(smooth) > 0)
    np.testing.assert_allclose(smooth[1], 0.03**2 / 0.2, rtol=0.03)  # d^2 / 2c near 0
    np.testing.assert_allclose(smooth[3], 2.0 - 0.1, atol=0.003)  # d - c far away


def test_one_step_oracle_tiny(capsys):
    results = _main("probes.py")(["--episodes", "6"])
    assert 0.0 <= results["success_rate"] <= results["either_oracle_or_controller"] <= 1.0
    assert "one-step distance oracle" in capsys.readouterr().out
