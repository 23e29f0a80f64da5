"""Can a Q network learn a reward's one-step values well enough to act on them greedily?

    .venv/bin/python research/learnability.py --labels distance --steps 60000
    .venv/bin/python research/learnability.py --labels reference --steps 60000
    .venv/bin/python research/learnability.py --labels distance --width 256 --steps 100000
    .venv/bin/python research/learnability.py --labels recipe --steps 300000 [--centred]
    .venv/bin/python research/learnability.py --labels recipe --centred --softness 0

A probe of the function-approximation side of issue 7, without the bootstrap: the
network (9-W-W-12, ReLU) is fitted *supervised* to the exact one-step rewards of all 12
actions, on the states its own greedy policy visits (DAgger: every 10,000 gradient steps
it drives 256 environments for 200 more steps with epsilon 0.1 and the new states are
labelled and added; the first states come from the labels' own argmax with 30% random
actions). Labels:

- ``distance``: ``50 (d - d'_a)``, the progress term's one-step value;
- ``reference``: ``(D(q - q_ref) - D(q'_a - q_ref)) / omega``, the reference term's, ``D``
  the joint distance with ``--softness`` (default: the recipe's, 30 degrees; 0 is the
  plain ``|.|_1`` that the rows recorded before the fifth session used);
- ``recipe``: the two summed, the trainer's dense reward with ``VARIANT_RECIPE``'s weights;

each minus 1 for a push against a joint limit (all of it in :class:`Labels`:
``--progress-weight``, ``--reference-weight``, ``--progress-softness`` c for the potential
``sqrt(d^2 + c^2) - c`` instead of ``d``). ``--tolerance`` ends the state-collecting
episodes there (the trainer's ``tolerance``); ``--onnx`` exports the fitted network.
The network is the trainer's ``QNetwork`` (``--centred``: ``centred_inputs``, the first
layer sees ``2 obs - 1``). Adam 1e-3 (3e-4 for the second half, or falling linearly to
``--lr-end``), batch 512 (``--batch``), Huber loss. Every ``--eval-every`` steps the greedy
policy runs the 1,000 episodes of ``bench/controller.py`` (tolerance 5 cm). The ceiling of
each, greedy on the exact labels, is in ``research/ik_oracle.py``.

Ways to fit the same labels differently (the seventh session's table in
``research/results.md``): ``--rank`` adds a loss on the actions' ranking
(:func:`rank_loss`), ``--focus`` samples the states unevenly (by regret, by the fit's
error, or by nearness to the target, the trainer's former ``replay_focus``), ``--recycle``
re-initialises dormant units (ReDo, ``research/redo.py``), ``--ema`` also measures
an exponential moving average of the weights (Polyak averaging of the iterates).
Diagnostics that are not the issue's network: ``--width``, and ``--relative-target`` (the
target given in joint 1's frame, :class:`RelativeTarget`).
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ivspec.envs.panda import BatchedPandaReach  # noqa: E402
from ivspec.envs.panda.constants import N_ACTIONS, N_ACTIVE  # noqa: E402
from ivspec.envs.panda.kinematics import forward_kinematics  # noqa: E402
from ivspec.train.ddqn import QNetwork, greedy_success_rate  # noqa: E402
from ivspec.train.export import export_onnx  # noqa: E402
from ivspec.train.panda import VARIANT_RECIPE  # noqa: E402
from research.panda_ik import reference_potential, solve_references  # noqa: E402
from research.probes import flange_potential, one_step_moves  # noqa: E402
from research.redo import recycle_dormant  # noqa: E402

N_ENVS = 256


@dataclass(frozen=True)
class Labels:
    """Which one-step rewards the probe fits (defaults: the recipe's)."""

    kind: str = "recipe"
    """``distance``, ``reference`` or ``recipe`` (the two summed)."""
    softness: float = VARIANT_RECIPE["reference_softness"]
    """The reference term's softness, degrees (``PandaRecipe.reference_softness``)."""
    rule: str = "nearer"
    """``target`` (``research/panda_ik.py``) or ``nearer`` (the trainer's rule)."""
    miss_penalty: float = 3000.0
    """Degrees per metre a posture misses the target by (``nearer`` only)."""
    progress_weight: float = VARIANT_RECIPE["progress_reward"]
    reference_weight: float = VARIANT_RECIPE["reference_reward"]
    progress_softness: float = 0.0
    """Metres: the progress potential ``flange_potential(d, progress_softness)``."""


class Labeller:
    """The one-step rewards (n, 12) of every action in each of ``batch``'s current states."""

    def __init__(self, spec: Labels, batch: BatchedPandaReach) -> None:
        self.spec, self.batch = spec, batch
        width = N_ACTIVE if spec.rule == "target" else 2 * N_ACTIVE + 2
        self.solved = np.zeros((batch.n_envs, width))
        self.refresh(np.ones(batch.n_envs, dtype=bool))

    def refresh(self, rows: np.ndarray) -> None:
        """New episodes in ``rows``: what their targets' reference potential needs."""
        if self.spec.kind != "distance" and rows.any():
            self.solved[rows] = solve_references(self.batch.target_position[rows], self.spec.rule)

    def joint_distance(self, q: np.ndarray) -> np.ndarray:
        """The reference term's potential (n,) at active joint angles ``q`` (n, 6)."""
        s = self.spec
        return reference_potential(q, self.solved, s.rule, s.softness, s.miss_penalty)

    @staticmethod
    def distance(q: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The flange's distance (n,) to ``target`` (n, 3) at joint angles ``q`` (n, 7)."""
        return np.linalg.norm(forward_kinematics(np.radians(q))[0] - target, axis=1)

    def progress_potential(self, q: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The progress term's potential (n,) at joint angles ``q`` (n, 7)."""
        return flange_potential(self.distance(q, target), self.spec.progress_softness)

    def __call__(self) -> np.ndarray:
        spec, p = self.spec, self.batch.params
        q, target = self.batch.q_deg, self.batch.target_position
        here = self.progress_potential(q, target) if spec.kind != "reference" else None
        before = self.joint_distance(q[:, :N_ACTIVE]) if spec.kind != "distance" else None
        labels = np.empty((q.shape[0], N_ACTIONS))
        for action, blocked, moved in one_step_moves(q, p):
            value = -blocked.astype(np.float64)
            if spec.kind != "reference":
                value += spec.progress_weight * (here - self.progress_potential(moved, target))
            if spec.kind != "distance":
                gained = before - self.joint_distance(moved[:, :N_ACTIVE])
                value += spec.reference_weight * gained / p.step_deg
            labels[:, action] = value
        return labels.astype(np.float32)


def rank_loss(values: torch.Tensor, labels: torch.Tensor, kind: str, scale: float) -> torch.Tensor:
    """A loss on the ranking of the actions (beside the Huber fit of their values).

    ``ce``: cross-entropy of ``softmax(values / scale)`` against ``softmax(labels / scale)``
    (policy distillation); ``margin``: the large-margin loss ``max_a (Q_a + scale [a != a*])
    - Q_a*`` towards the labels' best action ``a*`` (DQfD's supervised term).
    """
    if kind == "ce":
        teacher = F.softmax(labels / scale, dim=1)
        return -(teacher * F.log_softmax(values / scale, dim=1)).sum(dim=1).mean()
    best = labels.argmax(dim=1, keepdim=True)
    margin = torch.full_like(values, scale).scatter_(1, best, 0.0)
    return ((values + margin).max(dim=1).values - values.gather(1, best).squeeze(1)).mean()


def update_average(average: nn.Module, live: nn.Module, decay: float) -> None:
    """One step of the exponential moving average: each of ``average``'s parameters becomes
    ``decay * average + (1 - decay) * live``."""
    with torch.no_grad():
        for kept, now in zip(average.parameters(), live.parameters(), strict=True):
            kept.lerp_(now, 1.0 - decay)


class RelativeTarget(nn.Module):
    """A diagnostic input transform, not the issue's network: the target's x and y are
    given in joint 1's rotating frame (``u = x cos q1 + y sin q1``, ``v = -x sin q1 + y cos
    q1``, mapped to [0, 1] over the box's x range) instead of the base frame, so the network
    no longer has to learn the task's symmetry about the base axis itself."""

    def __init__(self, params) -> None:
        super().__init__()
        self.q1 = (float(params.lo[0]), float(params.span[0]))
        self.box = (
            float(params.box_lo[0]),
            float(params.box_span[0]),
            float(params.box_lo[1]),
            float(params.box_span[1]),
        )

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        q1 = torch.deg2rad(self.q1[0] + obs[:, 0] * self.q1[1])
        x = self.box[0] + obs[:, 6] * self.box[1]
        y = self.box[2] + obs[:, 7] * self.box[3]
        u = x * torch.cos(q1) + y * torch.sin(q1)
        v = -x * torch.sin(q1) + y * torch.cos(q1)
        scaled = [(w - self.box[0]) / self.box[1] for w in (u, v)]
        return torch.cat([obs[:, :6], torch.stack(scaled, 1), obs[:, 8:]], dim=1)


def greedy_success(net: nn.Module, episodes: int = 1000) -> float:
    """Greedy success at 5 cm on the episodes of ``bench/controller.py``."""
    return greedy_success_rate(net, BatchedPandaReach(episodes, seed=0))


def run(
    labels: Labels,
    width: int,
    steps: int,
    eval_every: int,
    centred: bool = False,
    seed: int = 0,
    batch_size: int = 512,
    lr_end: float | None = None,
    tolerance: float = 0.05,
    onnx_path: str | None = None,
    rank: str = "none",
    rank_weight: float = 1.0,
    rank_scale: float = 0.1,
    focus: str = "none",
    focus_strength: float = 1.0,
    recycle: float = 0.0,
    relative_target: bool = False,
    ema: float = 0.0,
) -> list[dict]:
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    batch = BatchedPandaReach(N_ENVS, seed=10_000 + seed, tolerance=tolerance)
    obs = batch.reset()
    label = Labeller(labels, batch)
    model = QNetwork(9, N_ACTIONS, (width, width), centred)
    encode = RelativeTarget(batch.params) if relative_target else nn.Identity()
    net = nn.Sequential(encode, model)  # what acts and is fitted; model is what is exported
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3)
    average = copy.deepcopy(net) if ema > 0 else None  # exponential average of the weights
    states: list[np.ndarray] = []
    targets: list[np.ndarray] = []
    distances: list[np.ndarray] = []  # the flange's distance to the target in each state

    def collect(n_steps: int, epsilon: float, expert: bool) -> None:
        nonlocal obs
        for _ in range(n_steps):
            values = label()
            states.append(obs.copy())
            targets.append(values)
            if focus == "near":
                distances.append(label.distance(batch.q_deg, batch.target_position))
            if expert:
                actions = values.argmax(axis=1)
            else:
                with torch.no_grad():
                    actions = net(torch.from_numpy(obs)).argmax(dim=1).numpy()
            explore = rng.random(N_ENVS) < epsilon
            actions[explore] = rng.integers(0, N_ACTIONS, explore.sum())
            obs, _, terminated, truncated, _ = batch.step(actions.astype(np.int64))
            label.refresh(terminated | truncated)

    def dataset() -> tuple[torch.Tensor, torch.Tensor]:
        return torch.from_numpy(np.concatenate(states)), torch.from_numpy(np.concatenate(targets))

    def sampler() -> np.ndarray | None:
        """Cumulative sampling weights of the states (None: uniform)."""
        if focus == "none":
            return None
        if focus == "near":
            d = np.concatenate(distances)
            return np.cumsum(1.0 + focus_strength * np.exp(-d / 0.1))
        with torch.no_grad():
            values = torch.cat([net(x[i : i + 65536]) for i in range(0, len(x), 65536)])
        if focus == "regret":
            chosen = y.gather(1, values.argmax(dim=1, keepdim=True)).squeeze(1)
            weight = 1.0 + focus_strength * (y.max(dim=1).values - chosen) / 0.1
        else:
            error = F.smooth_l1_loss(values, y, reduction="none").mean(dim=1)
            weight = (error + 1e-3) ** focus_strength
        return np.cumsum(weight.double().numpy())

    start = time.perf_counter()
    collect(600, 0.3, expert=True)
    x, y = dataset()
    cumulative = None
    rows = []
    for step in range(1, steps + 1):
        if lr_end is not None and step > steps // 2:
            fall = (step - steps // 2) / (steps - steps // 2)
            for group in optimizer.param_groups:
                group["lr"] = 1e-3 + fall * (lr_end - 1e-3)
        if step % 10_000 == 0:
            if lr_end is None and step >= steps // 2:
                for group in optimizer.param_groups:
                    group["lr"] = 3e-4
            if recycle > 0:
                sample = encode(x[torch.randint(0, len(x), (8192,))])
                recycled = recycle_dormant(model, optimizer, sample, recycle)
                print(f"step={step}, recycled={recycled}", flush=True)
            collect(200, 0.1, expert=False)
            x, y = dataset()
            cumulative = sampler()
        if cumulative is None:
            pick = torch.randint(0, len(x), (batch_size,))
        else:
            draws = rng.random(batch_size) * cumulative[-1]
            pick = torch.from_numpy(np.minimum(np.searchsorted(cumulative, draws), len(x) - 1))
        values, labels_ = net(x[pick]), y[pick]
        loss = F.smooth_l1_loss(values, labels_)
        if rank != "none":
            loss = loss + rank_weight * rank_loss(values, labels_, rank, rank_scale)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if average is not None:
            update_average(average, net, ema)
        if step % eval_every == 0 or step == steps:
            row = {
                "step": step,
                "greedy_success": greedy_success(net),
                "loss": loss.item(),
                "states": len(x),
                "wall_s": time.perf_counter() - start,
            }
            if average is not None:
                row["ema_success"] = greedy_success(average)
            print(
                ", ".join(
                    f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()
                ),
                flush=True,
            )
            rows.append(row)
    if onnx_path:
        export_onnx(model, onnx_path)
    return rows


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--labels", choices=("distance", "reference", "recipe"), default=Labels.kind
    )
    parser.add_argument("--width", type=int, default=64, help="hidden width (the paper's: 64)")
    parser.add_argument("--steps", type=int, default=60_000, help="gradient steps")
    parser.add_argument("--eval-every", type=int, default=20_000)
    parser.add_argument("--centred", action="store_true", help="centred_inputs, as the recipe")
    parser.add_argument("--batch", type=int, default=512, help="states per gradient step")
    parser.add_argument("--seed", type=int, default=0, help="torch, exploration and states")
    parser.add_argument(
        "--softness",
        type=float,
        default=Labels.softness,
        help="the reference term's softness in degrees (PandaRecipe.reference_softness; "
        "default: the recipe's)",
    )
    parser.add_argument(
        "--reference",
        choices=("target", "nearer"),
        default=Labels.rule,
        help="target: the trainer's reference configuration, a posture chosen by the target; "
        "nearer: the nearer of the facing and mirrored solutions to the arm (default: the "
        "recipe's)",
    )
    parser.add_argument(
        "--miss-penalty",
        type=float,
        default=Labels.miss_penalty,
        help="with --reference nearer: degrees per metre a posture's flange misses the target",
    )
    parser.add_argument(
        "--lr-end",
        type=float,
        default=None,
        help="Adam's step size falls linearly from 1e-3 to this over the second half "
        "(default: 3e-4 from the middle on)",
    )
    parser.add_argument(
        "--tolerance",
        type=float,
        default=0.05,
        help="metres: where the episodes that collect training states end (the trainer's "
        "PandaRecipe.tolerance); the greedy measurement stays at 5 cm",
    )
    parser.add_argument(
        "--progress-softness",
        type=float,
        default=Labels.progress_softness,
        help="metres: the progress term's potential is sqrt(d^2 + c^2) - c instead of d",
    )
    parser.add_argument(
        "--progress-weight",
        type=float,
        default=Labels.progress_weight,
        help="the progress term's weight (default: the recipe's)",
    )
    parser.add_argument(
        "--reference-weight",
        type=float,
        default=Labels.reference_weight,
        help="the reference term's weight (default: the recipe's)",
    )
    parser.add_argument("--onnx", metavar="PATH", help="export the fitted network here")
    parser.add_argument(
        "--rank",
        choices=("none", "ce", "margin"),
        default="none",
        help="add a loss on the actions' ranking (see rank_loss)",
    )
    parser.add_argument("--rank-weight", type=float, default=1.0, help="its weight")
    parser.add_argument(
        "--rank-scale", type=float, default=0.1, help="ce: the temperature; margin: the margin"
    )
    parser.add_argument(
        "--focus",
        choices=("none", "regret", "error", "near"),
        default="none",
        help="sample states by the greedy action's regret (1 + k regret / 0.1), "
        "by the fit's error (PER-like, error ** k), reweighted every 10,000 "
        "steps, or by nearness to the target (1 + k exp(-d / 0.1 m))",
    )
    parser.add_argument("--focus-strength", type=float, default=1.0, help="k")
    parser.add_argument(
        "--relative-target",
        action="store_true",
        help="diagnostic, not the issue's network: the target's x, y in joint "
        "1's frame (RelativeTarget)",
    )
    parser.add_argument(
        "--recycle",
        type=float,
        default=0.0,
        metavar="TAU",
        help="every 10,000 steps re-initialise the hidden units whose mean "
        "activation is under TAU of their layer's (ReDo; 0: never)",
    )
    parser.add_argument(
        "--ema",
        type=float,
        default=0.0,
        metavar="DECAY",
        help="also measure an exponential moving average of the weights "
        "(each step keeps DECAY of it; 0: none; --onnx still exports the "
        "live weights)",
    )
    args = parser.parse_args(argv)
    if not 0.0 <= args.ema < 1.0:
        parser.error("--ema needs 0 <= DECAY < 1")
    if args.relative_target and args.onnx:
        parser.error("--onnx exports the issue's network; --relative-target changes its inputs")
    torch.set_num_threads(1)
    labels = Labels(
        args.labels,
        args.softness,
        args.reference,
        args.miss_penalty,
        args.progress_weight,
        args.reference_weight,
        args.progress_softness,
    )
    extras = [f"{args.steps} steps", f"batch {args.batch}", f"seed {args.seed}"]
    if args.lr_end is not None:
        extras.append(f"lr 1e-3 -> {args.lr_end:g}")
    if args.tolerance != 0.05:
        extras.append(f"states to {args.tolerance:g} m")
    if args.rank != "none":
        extras.append(f"rank {args.rank} x{args.rank_weight:g} (scale {args.rank_scale:g})")
    if args.focus != "none":
        extras.append(f"focus {args.focus} k={args.focus_strength:g}")
    if args.relative_target:
        extras.append("target in joint 1's frame")
    if args.recycle:
        extras.append(f"recycle at {args.recycle:g}")
    if args.ema:
        extras.append(f"weights averaged at {args.ema:g}")
    print(
        f"network 9-{args.width}-{args.width}-12{' centred' if args.centred else ''}, "
        f"{', '.join(extras)}; {labels}"
    )
    return run(
        labels,
        args.width,
        args.steps,
        args.eval_every,
        args.centred,
        seed=args.seed,
        batch_size=args.batch,
        lr_end=args.lr_end,
        tolerance=args.tolerance,
        onnx_path=args.onnx,
        rank=args.rank,
        rank_weight=args.rank_weight,
        rank_scale=args.rank_scale,
        focus=args.focus,
        focus_strength=args.focus_strength,
        recycle=args.recycle,
        relative_target=args.relative_target,
        ema=args.ema,
    )


if __name__ == "__main__":
    main()
