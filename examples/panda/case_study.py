"""The Panda case study end to end: verify, compare, shield, run episodes, write the doc.

    .venv/bin/python examples/panda/case_study.py            # or: make case-study

1. checks ``specs/panda_workspace.ivs`` on Model A and Model B twice: the paper's way
   (``uniform=N``, interval bounds) and ivspec's measure mode (symbolic bounds, a
   per-property timeout): per property the sound bracket [proven unsafe, not proven
   safe] of the failure rate and the engine's sampled estimate, with progress snapshots
   of the proven volumes (the curve ``examples/panda/measure_curve.png``);
2. builds a runtime shield per model from its measure run (boxes widened to float32
   corners plus a few ulps, see docs/shield.md);
3. samples every property's region densely through onnxruntime (no engine code): a
   check of the bracket and of the engine's estimate, and of the shield, which must
   forbid the action at every sample where the network picks it;
4. runs greedy episodes (onnxruntime, batched env) unshielded and shielded, counting
   ``limit_violation`` flags, successes and interventions;
5. writes ``docs/case-study.md`` and its verdict maps in ``docs/case-study/``.

The defaults are the real run (30 s per property, ``--jobs 2``: about 30 minutes on two
cores); they write the doc, its maps and the curve in place (``--doc``, ``--fig-dir``,
``--curve``). A quick try: ``--timeout 2 --uniform 4096 --episodes 1000 --doc /tmp/cs/cs.md
--fig-dir /tmp/cs/fig --curve /tmp/cs/curve.png``.

Every number in the doc comes from this run. Model paths are arguments
(``--model-a``, ``--model-b``); the shipped ``examples/panda/model_{a,b}.onnx`` are
the defaults.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from bench.results import machine  # noqa: E402

HERE = Path(__file__).resolve().parent
PAPER_TOTALS = {"A": 0.1233, "B": 0.0012}
"""The paper's Table I totals (Corsi et al., IRC 2020): Model A 12.33 %, Model B 0.12 %."""
JOINT_UNIT, TARGET_UNIT = "°", "m"


@dataclass
class Config:
    """What one run of the case study does."""

    model_a: Path = HERE / "model_a.onnx"
    model_b: Path = HERE / "model_b.onnx"
    spec: Path = ROOT / "specs" / "panda_workspace.ivs"
    uniform: int = 4**9
    """Sub-areas per property in the paper's mode (interval bounds, no refinement)."""
    timeout: float = 30.0
    """Seconds per property of the measure run (symbolic bounds), its estimate included."""
    estimate: int = 200_000
    """Points of the engine's sampled estimate per property in the measure run
    (``check(..., estimate=N)``; it takes at most a quarter of the timeout)."""
    samples: int = 200_000
    """Uniform samples per property for the case study's own sampling (no engine code)."""
    episodes: int = 10_000
    seed: int = 0
    """Base seed of the episodes (sub-env i uses seed + i) and of the checks."""
    widen_ulps: int = 2
    """float32 ulps the shield widens every box by (after rounding it out to float32)."""
    maps: int = 3
    """Verdict maps drawn (the worst properties of the measure runs)."""
    map_timeout: float = 5.0
    """Seconds of the 2-D measure check behind each verdict map."""
    jobs: int = 2
    """Threads for bounding, in both runs."""
    properties: tuple[str, ...] = ()
    """Glob patterns on property names; empty: all."""
    doc: Path = ROOT / "docs" / "case-study.md"
    fig_dir: Path = ROOT / "docs" / "case-study"
    curve: Path = HERE / "measure_curve.png"
    """The plot of the proven-safe volume against time."""
    command: str = ""
    """How the run was started, for the doc."""


@dataclass
class Episodes:
    """Greedy episodes of one model, shielded or not."""

    label: str
    episodes: int
    success_rate: float
    violations: int
    """Limit-violating steps, all episodes together."""
    episodes_with_violation: int
    mean_steps: float
    steps: int
    interventions: int
    kinds: dict[str, int] = field(default_factory=dict)
    shield_s: float = 0.0
    """Seconds spent in the shield's ``decide_batch``."""
    wall_s: float = 0.0


@dataclass
class Sampled:
    """Uniform samples of one property's region, run through onnxruntime."""

    name: str
    samples: int
    failures: int
    """Samples where the network picks the property's action (the property fails there)."""
    low: float
    high: float
    """Wilson 95% interval of the failure rate."""
    shield_missed: int
    """Failing samples where the shield still allows the action (must be 0)."""

    @property
    def rate(self) -> float:
        return self.failures / self.samples


@dataclass
class ModelRun:
    name: str
    path: Path
    sha256: str
    uniform: object = None
    """Report of the paper's uniform run."""
    measure: object = None
    """Report of the measure run; its sub-areas are dropped once the shield is built from
    them (:func:`shield_and_lighten`)."""
    map_dims: dict[str, tuple[int, int]] = field(default_factory=dict)
    """Per property of the measure run: the two inputs its verdict map would show
    (:func:`map_dims`), taken before the sub-areas were dropped."""
    snapshots: dict[str, list[tuple[float, float, float]]] = field(default_factory=dict)
    """Per property of the measure run: (seconds, proven safe, proven unsafe) as the run
    went, from its progress callback, ending with the result's own volumes."""
    uniform_s: float = 0.0
    measure_s: float = 0.0
    shield: object = None
    """The model's shield while its sampling and episodes run (then dropped: one model's
    shield over 24 measure runs takes gigabytes)."""
    shield_boxes: int = 0
    """Sub-areas the shield holds."""
    shield_build_s: float = 0.0
    sampled: list[Sampled] = field(default_factory=list)
    sample_s: float = 0.0
    runs: list[Episodes] = field(default_factory=list)


@dataclass
class CaseStudy:
    config: Config
    models: list[ModelRun]
    maps: list
    started: dt.datetime
    wall_s: float
    curve: Path | None = None
    """The proven-safe volume against time (None: no ``theta_*`` property ran)."""


# ---------------------------------------------------------------- helpers


def say(message: str, t0: float) -> None:
    print(f"[case-study {time.monotonic() - t0:7.1f} s] {message}", flush=True)


def pct(x: float) -> str:
    """A fraction as a percentage with enough digits for small rates."""
    x = 100.0 * float(x)
    if x == 0:
        return "0%"
    if x == 100:
        return "100%"
    if x > 99.99:
        return ">99.99%"
    return f"{x:.2f}%" if x >= 0.01 else f"{x:.2g}%"


# ---------------------------------------------------------------- the stages


def verify(run: ModelRun, network, cfg: Config, t0: float) -> None:
    """Both runs, one property at a time (a progress line each)."""
    run.uniform, run.uniform_s = check_all(
        run,
        network,
        cfg,
        t0,
        "uniform",
        light=True,
        method="interval",
        uniform=cfg.uniform,
        estimate=0,
    )
    run.measure, run.measure_s = check_all(
        run,
        network,
        cfg,
        t0,
        "measure",
        light=False,
        snapshots=run.snapshots,
        method="symbolic",
        mode="measure",
        timeout=cfg.timeout,
        estimate=cfg.estimate,
    )


def check_all(
    run: ModelRun,
    network,
    cfg: Config,
    t0: float,
    what: str,
    *,
    light: bool,
    snapshots: dict | None = None,
    **options,
):
    """Every selected property checked with ``options``; with ``snapshots``, each
    property's proven volumes over time recorded there."""
    import fnmatch

    import ivspec
    from ivspec.engine.result import Report
    from ivspec.lang import open_problems

    problems = [
        p
        for p in open_problems(cfg.spec, network.n_inputs, network.n_outputs)
        if not cfg.properties or any(fnmatch.fnmatchcase(p.name, pat) for pat in cfg.properties)
    ]
    shown = ", ".join(f"{k}={v}" for k, v in options.items())
    say(f"model {run.name}, {what} run ({shown}): {len(problems)} properties", t0)
    start = time.monotonic()
    results = []
    for i, problem in enumerate(problems):
        record = None
        if snapshots is not None:
            trace = snapshots.setdefault(problem.name, [(0.0, 0.0, 0.0)])

            def record(p, trace=trace):
                trace.append((p.elapsed_s, max(0.0, p.decided - p.unsafe), p.unsafe))

        report = ivspec.check(
            network, problem, seed=cfg.seed, jobs=cfg.jobs, progress=record, **options
        )
        result = report.properties[0]
        if snapshots is not None:
            trace.append((result.time_s, result.volume.safe, result.volume.unsafe))
        if light:
            result = result.without_areas()  # the doc needs none of the uniform run's
        results.append(result)
        e = result.estimate
        sampled = f", estimate {pct(e.rate)}" if e is not None else ""
        say(
            f"  {run.name} {what} {i + 1}/{len(problems)} {result.name}: "
            f"{result.verdict.value}, bracket [{pct(result.volume.unsafe)}, "
            f"{pct(result.failure_rate)}]{sampled}, {result.subareas:,} sub-areas, "
            f"{result.time_s:.1f} s",
            t0,
        )
    wall = time.monotonic() - start
    out = Report(
        properties=tuple(results),
        model_sha256=network.sha256,
        model_path=str(run.path),
        spec_path=str(cfg.spec),
        options=report.options,
    )
    summary(run.name, what, out, wall, t0)
    return out, wall


def summary(name: str, what: str, report, wall: float, t0: float) -> None:
    parts = []
    for prefix in ("theta_", "band_"):
        fam = [p.failure_rate for p in report.properties if p.name.startswith(prefix)]
        if fam:
            parts.append(f"{prefix}* mean failure {pct(float(np.mean(fam)))}")
    say(f"{name} {what}: done in {wall:.1f} s; " + ", ".join(parts), t0)


def shield_and_lighten(run: ModelRun, cfg: Config, t0: float) -> None:
    """Build the model's shield from its measure run's sub-areas, and drop them from the
    run (after taking what the maps need): a property's sub-areas not proven safe, with
    their halfspaces, take up to ~450 MB, and a shield over 24 of them gigabytes."""
    import dataclasses
    import gc

    from ivspec.report.areas import UnsafeAreas
    from ivspec.shield import Shield

    start = time.monotonic()
    areas = UnsafeAreas.from_report(run.measure, raw=False)  # what Shield.from_report does
    gathered = time.monotonic() - start
    run.map_dims = {p.name: map_dims(p) for p in run.measure.properties}
    light = tuple(p.without_areas() for p in run.measure.properties)
    run.measure = dataclasses.replace(run.measure, properties=light)
    gc.collect()  # the report's sub-areas are gone; the shield keeps the areas' arrays
    start = time.monotonic()
    run.shield = Shield.from_areas(areas, widen_ulps=cfg.widen_ulps)
    run.shield_build_s = gathered + time.monotonic() - start
    run.shield_boxes = int(run.shield.unsafe_lo.shape[0])
    say(
        f"model {run.name}: shield over {run.shield_boxes:,} sub-areas not "
        f"proven safe, built in {run.shield_build_s:.1f} s",
        t0,
    )


def wilson(failures: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion."""
    p = failures / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def inward(bound: np.ndarray, dtype, up: bool = True) -> np.ndarray:
    """``bound`` rounded to ``dtype`` towards the inside of its box: a lower bound (``up``)
    to the nearest value at or above it, an upper bound to the nearest at or below it."""
    rounded = bound.astype(dtype)
    if up:
        return np.where(rounded < bound, np.nextafter(rounded, np.array(np.inf, dtype)), rounded)
    return np.where(rounded > bound, np.nextafter(rounded, np.array(-np.inf, dtype)), rounded)


def sample_regions(run: ModelRun, network, cfg: Config, t0: float) -> None:
    """``cfg.samples`` uniform points per property region, the network's choice there from
    onnxruntime, and the shield's mask at the points where that choice breaks the property.

    Shares no code with the engine: the region boxes come from the spec, the outputs from
    the ONNX file. The failure test is the property's own ("action k's value is below some
    other action's" fails where it is at least every other's).
    """
    rng = np.random.default_rng(cfg.seed)
    start = time.monotonic()
    for result in run.measure.properties:
        problem = result.problem
        k = problem.action
        if k is None:
            continue
        lo = np.concatenate([c.lo for c in problem.cases])
        hi = np.concatenate([c.hi for c in problem.cases])
        free = (hi - lo) > 0
        volume = np.prod(np.where(free, hi - lo, 1.0), axis=1)
        box = rng.choice(len(lo), size=cfg.samples, p=volume / volume.sum())
        x = lo[box] + (hi[box] - lo[box]) * rng.random((cfg.samples, lo.shape[1]))
        lo_in, hi_in = inward(lo[box], network.dtype), inward(hi[box], network.dtype, up=False)
        x = np.clip(x.astype(network.dtype), lo_in, hi_in)
        y = network.run_onnx(x)
        others = np.delete(y, k, axis=1).max(axis=1)
        fails = y[:, k] >= others
        missed = int(run.shield.allowed(x[fails])[:, k].sum()) if fails.any() else 0
        n_fail = int(fails.sum())
        run.sampled.append(
            Sampled(result.name, cfg.samples, n_fail, *wilson(n_fail, cfg.samples), missed)
        )
    run.sample_s = time.monotonic() - start
    for prefix in ("theta_", "band_"):
        fam = [s for s in run.sampled if s.name.startswith(prefix)]
        if fam:
            say(
                f"model {run.name}: {prefix}* sampled failure "
                f"{pct(float(np.mean([s.rate for s in fam])))}",
                t0,
            )
    missed = sum(s.shield_missed for s in run.sampled)
    say(
        f"model {run.name}: {len(run.sampled)} regions sampled in {run.sample_s:.1f} s; "
        f"failing samples the shield lets through: {missed}",
        t0,
    )


def episodes(run: ModelRun, network, shield, cfg: Config, t0: float) -> Episodes:
    """``cfg.episodes`` greedy episodes, all at once in the batched env (first episode
    of each sub-env; the same starts and targets for every model and shield)."""
    from ivspec.envs.panda import BatchedPandaReach

    label = f"{run.name} {'shielded' if shield is not None else 'unshielded'}"
    say(f"episodes: {label}, {cfg.episodes:,}", t0)
    start = time.monotonic()
    n = cfg.episodes
    env = BatchedPandaReach(n, seed=cfg.seed)
    obs = env.reset()
    done = np.zeros(n, dtype=bool)
    success = np.zeros(n, dtype=bool)
    violations = np.zeros(n, dtype=np.int64)
    lengths = np.zeros(n, dtype=np.int64)
    interventions = 0
    kinds: dict[str, int] = {}
    shield_s = 0.0
    while not done.all():
        active = np.flatnonzero(~done)
        q = network.run_onnx(obs[active])
        actions = np.zeros(n, dtype=np.int64)
        if shield is None:
            actions[active] = np.argmax(q, axis=1)
        else:
            tick = time.monotonic()
            decision = shield.decide_batch(obs[active], q)
            shield_s += time.monotonic() - tick
            actions[active] = decision.actions
            interventions += int(decision.intervened.sum())
            for kind, count in zip(*np.unique(decision.kinds, return_counts=True), strict=True):
                kinds[str(kind)] = kinds.get(str(kind), 0) + int(count)
        obs, _, terminated, truncated, info = env.step(actions)
        violations[active] += info.limit_violation[active]
        ended = active[(terminated | truncated)[active]]
        success[ended] = info.is_success[ended]
        lengths[ended] = info.episode_steps[ended]
        done[ended] = True
    result = Episodes(
        label=label,
        episodes=n,
        success_rate=float(success.mean()),
        violations=int(violations.sum()),
        episodes_with_violation=int((violations > 0).sum()),
        mean_steps=float(lengths.mean()),
        steps=int(lengths.sum()),
        interventions=interventions,
        kinds=kinds,
        shield_s=shield_s,
        wall_s=time.monotonic() - start,
    )
    say(
        f"episodes: {label}: success {pct(result.success_rate)}, {result.violations:,} "
        f"limit violations, {result.interventions:,} interventions",
        t0,
    )
    return result


def free_dims(result) -> list[int]:
    lo = np.concatenate([c.lo for c in result.problem.cases])
    hi = np.concatenate([c.hi for c in result.problem.cases])
    return [d for d in range(lo.shape[1]) if np.any(hi[:, d] > lo[:, d])]


def map_dims(result) -> tuple[int, int]:
    """The two free inputs the verifier bisected most on the sub-areas not proven safe."""
    dims = free_dims(result)
    lo = np.concatenate([c.lo for c in result.problem.cases]).min(axis=0)
    hi = np.concatenate([c.hi for c in result.problem.cases]).max(axis=0)
    width = np.asarray(result.unsafe_hi) - np.asarray(result.unsafe_lo)
    if width.shape[0] == 0:
        return dims[0], dims[1]
    splits = np.log2((hi - lo)[dims] / np.maximum(width[:, dims], 1e-300)).mean(axis=0)
    order = np.argsort(-splits, kind="stable")
    first, second = dims[order[0]], dims[order[1]]
    return (min(first, second), max(first, second))


@dataclass
class VerdictMap:
    model: str
    property: str
    png: Path
    dims: tuple[int, int]
    at: np.ndarray
    """Network-unit values of the inputs not plotted (and of the plotted ones: unused)."""
    slice_result: object
    """The 2-D check of the slice that the map draws."""


def slice_problem(result, dims: tuple[int, int], at: np.ndarray):
    """The property restricted to the 2-D slice through ``at`` on inputs ``dims``."""
    import dataclasses

    other = [d for d in range(result.problem.n_inputs) if d not in dims]
    cases = []
    for case in result.problem.cases:
        lo, hi = case.lo.copy(), case.hi.copy()
        inside = np.all((lo[:, other] <= at[other]) & (at[other] <= hi[:, other]), axis=1)
        lo[:, other] = at[other]
        hi[:, other] = at[other]
        if inside.any():
            cases.append(dataclasses.replace(case, lo=lo[inside], hi=hi[inside]))
    return dataclasses.replace(result.problem, cases=tuple(cases))


def draw_maps(models: Sequence[ModelRun], nets, cfg: Config, t0: float) -> list[VerdictMap]:
    """Verdict maps of the worst properties of the measure runs, each a fresh measure check
    of a 2-D slice (the 9-D run is too coarse to show in a plane)."""
    import ivspec
    from ivspec.report.plot import plot_verdict_map, region_centre

    # worst first; a property with some volume proven safe shows where its boundary lies,
    # so it goes before one left wholly unproven
    ranked = sorted(
        (
            (p.failure_rate, p.volume.safe > 0, p.volume.unsafe, m.name, i)
            for m in models
            for i, p in enumerate(m.measure.properties)
            if p.failure_rate > 0
        ),
        key=lambda t: (not t[1], -t[0], -t[2], t[3], t[4]),
    )
    cfg.fig_dir.mkdir(parents=True, exist_ok=True)
    for stale in cfg.fig_dir.glob("map_*.png"):  # maps of an earlier run's worst properties
        stale.unlink()
    drawn = []
    for *_, name, i in ranked[: cfg.maps]:
        model = next(m for m in models if m.name == name)
        result = model.measure.properties[i]
        dims = model.map_dims[result.name]
        at = (
            np.asarray(result.counterexamples[0].input, dtype=np.float64)
            if result.counterexamples
            else region_centre(result)
        )
        flat = ivspec.check(
            nets[name],
            slice_problem(result, dims, at),
            mode="measure",
            timeout=cfg.map_timeout,
            max_depth=16,
            estimate=0,
            seed=cfg.seed,
        ).properties[0]
        png = cfg.fig_dir / f"map_{name}_{result.name}.png"
        plot_verdict_map(
            flat,
            dims,
            png,
            at={d: float(v) for d, v in enumerate(at)},
            title=f"Model {name}, {result.name} on a 2-D slice: "
            f"{flat.verdict.name}, failure rate {pct(flat.failure_rate)}",
        )
        say(
            f"verdict map {png.relative_to(cfg.fig_dir.parent)} (slice: failure "
            f"{pct(flat.failure_rate)}, {flat.subareas:,} sub-areas)",
            t0,
        )
        drawn.append(VerdictMap(name, result.name, png, dims, at, flat))
    return drawn


# ---------------------------------------------------------------- the doc


def model_status(study: CaseStudy) -> list[str]:
    """Honest notes on what the models are: stand-ins, the README's status, their success."""
    import re

    cfg = study.config
    lines = []
    shipped = {HERE / "model_a.onnx", HERE / "model_b.onnx"}
    paths = {Path(cfg.model_a).resolve(), Path(cfg.model_b).resolve()}
    if not paths <= shipped:
        lines.append(
            "**These are stand-in models, not the shipped Model A and Model B**: "
            "the run was pointed at other files (listed above). Their numbers say "
            "nothing about the trained policies."
        )
    readme = HERE / "README.md"
    text = readme.read_text() if readme.is_file() else ""
    status = re.search(r"^> \*\*(Not yet[^*]*)\*\*", text, flags=re.MULTILINE)
    if status:
        lines.append(f"`examples/panda/README.md` says of the shipped models: *{status.group(1)}*")
    plain = {
        m.name: r.success_rate
        for m in study.models
        for r in m.runs
        if r.label.endswith("unshielded")
    }
    if plain and min(plain.values()) < 0.95:
        rates = ", ".join(f"Model {k} {pct(v)}" for k, v in sorted(plain.items()))
        lines.append(
            f"Greedy success at 5 cm in this run (unshielded): {rates}; issue 7's "
            "target is 95% for Model B. These policies are **short of it**: read "
            "the failure rates below as those of such policies, not of the "
            "paper's."
        )
    return lines


def write_doc(study: CaseStudy) -> None:
    cfg = study.config
    a, b = study.models
    out: list[str] = []
    w = out.append
    w("# Case study: the Panda workspace properties, Model A against Model B\n")
    w(
        "> Generated by `examples/panda/case_study.py` (`make case-study`). Every number on "
        "this page comes from that run; rerun it to refresh the page.\n"
    )
    w(f"- Command: `{cfg.command}`")
    w(f"- Date (UTC): {study.started:%Y-%m-%d %H:%M}; total run time {study.wall_s:.0f} s")
    w(f"- Machine: {machine()}; ivspec ran with `jobs={cfg.jobs}`")
    w(f"- Spec: `{os.path.relpath(cfg.spec, ROOT)}` ({len(a.measure.properties)} properties)")
    for m in study.models:
        w(f"- Model {m.name}: `{_rel(m.path)}` (sha256 `{m.sha256[:16]}…`)")
    w("")
    for line in model_status(study):
        w(f"> {line}\n")

    w("## How it was checked\n")
    w(
        f'- **Measure mode** (ivspec\'s answer): symbolic bounds, `mode="measure"`, '
        f"`timeout={cfg.timeout:g}` s per property, `jobs={cfg.jobs}`: best-first "
        "refinement with partial credit, stopped by the timeout. Per property the sound "
        "bracket [proven unsafe, not proven safe] of the failure rate (the part the timeout "
        f"left undecided counts on the unsafe side), and the engine's sampled estimate "
        f"(`estimate={cfg.estimate:,}` uniform points through onnxruntime, within the same "
        "timeout)."
    )
    w(
        f"- **The paper's method**: every property's region cut into N = {cfg.uniform:,} "
        'equal sub-areas over its non-pinned inputs (`uniform=N`, `method="interval"`), each '
        "bounded once; the failure rate is the fraction of sub-areas not proven safe."
    )
    w(
        f"- **Sampling**: {cfg.samples:,} uniform points per property region through "
        "onnxruntime by this script, sharing no code with the engine: a check of the bracket, "
        "the engine's estimate and the shield."
    )
    w(
        "- The `theta_jL/R` properties are the paper's 12 (joint j pinned at its limit, "
        "`x_j in [1, 1]`); `band_jL/R` are the same within one 2° step of it (`x_j in "
        "[1 - 2/240, 1]`, `[0, 2/240]`), the states from which the action would pass the limit.\n"
    )

    w("## Table I: the verifier's answer\n")
    _answer_section(w, study)

    w("## The proven-safe volume against time\n")
    if study.curve is None:
        w("No `theta_*` property ran: no curve.\n")
    else:
        w(
            "The measure run's progress snapshots (every quarter second or so): the volume "
            "proven safe against the seconds spent on the property, the mean over the paper's "
            "12 per model in bold, one faint line per property. The first part of each run "
            "draws the sampled estimate, then the counterexample search, before any volume "
            "is proven. After its end a property keeps its final volume.\n"
        )
        w(f"![proven-safe volume against time]({os.path.relpath(study.curve, cfg.doc.parent)})\n")
        marks = [t for t in (1.0, 5.0, 10.0, 15.0, 30.0, 60.0, 120.0) if t < cfg.timeout]
        _, lines = curve(study.models, times=[*marks, np.inf])
        cells = []
        for m in study.models:
            values = lines[m.name].mean(axis=0)
            at = [f"{pct(v)} at {t:g} s" for t, v in zip(marks, values, strict=False)]
            cells.append(f"Model {m.name} " + ", ".join([*at, f"{pct(values[-1])} at the end"]))
        w("Mean proven safe over the paper's 12: " + "; ".join(cells) + ".\n")

    w("## The measure run per property\n")
    _details_table(w, study)

    w("## The paper's method: interval bounds on a uniform grid\n")
    _table_one(w, study)

    w("## Sampled failure rate: what the networks actually do\n")
    _sampled_section(w, study)

    w("## Counterexamples\n")
    _counterexamples(w, study)

    w("## Verdict maps\n")
    if not study.maps:
        w("No property has a sub-area left unproven: nothing to draw.\n")
    if study.maps:
        w(
            "Each map is a 2-D slice of one of the worst properties of the measure run (highest "
            "failure rate, those with some volume proven safe first), checked afresh on the "
            f"slice (measure mode, timeout {cfg.map_timeout:g} s, at most 16 bisections): the "
            "9-D run's sub-areas are too coarse to show in a plane. The two inputs drawn are "
            "those the 9-D run bisected most; the others are fixed at the property's first "
            "counterexample (else at the region's centre). Green: proven safe, red: proven "
            "unsafe, grey: undecided, x: a counterexample.\n"
        )
    for vm in study.maps:
        full = next(m for m in study.models if m.name == vm.model).measure
        full = next(p for p in full.properties if p.name == vm.property)
        flat = vm.slice_result
        names = full.problem.input_names
        raw = full.problem.raw_inputs(vm.at)
        fixed = ", ".join(
            f"{names[d]} = {raw[d]:.4g}{_unit(d)}" for d in range(len(names)) if d not in vm.dims
        )
        w(
            f"**Model {vm.model}, `{vm.property}`** (9-D: {pct(full.failure_rate)} not proven "
            f"safe, {pct(full.volume.unsafe)} proven unsafe). Slice on `{names[vm.dims[0]]}` "
            f"and `{names[vm.dims[1]]}` at {fixed}: {flat.verdict.value}, "
            f"{pct(flat.volume.safe)} safe, {pct(flat.volume.unsafe)} unsafe, "
            f"{pct(flat.volume.undecided)} undecided, {flat.subareas:,} sub-areas in "
            f"{flat.time_s:.1f} s.\n"
        )
        w(
            f"![verdict map, Model {vm.model}, {vm.property}]"
            f"({os.path.relpath(vm.png, cfg.doc.parent)})\n"
        )

    w("## The shield in closed loop\n")
    _shield_section(w, study)
    cfg.doc.parent.mkdir(parents=True, exist_ok=True)
    cfg.doc.write_text("\n".join(out).rstrip() + "\n")


def _unit(d: int) -> str:
    return JOINT_UNIT if d < 6 else f" {TARGET_UNIT}"


def _rel(path: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def _family(results, prefix: str):
    return [p for p in results if p.name.startswith(prefix)]


def _table_one(w, study: CaseStudy) -> None:
    a, b = study.models
    w(
        "The paper's Table I computed its way, for comparison: each property's region cut "
        f"into N = {study.config.uniform:,} equal cells, each bounded once with plain "
        "intervals; the failure rate is the share of cells not proven safe.\n"
    )
    w("| property | Model A | Model B | time A (s) | time B (s) |")
    w("|---|---:|---:|---:|---:|")
    for pa, pb in zip(a.uniform.properties, b.uniform.properties, strict=True):
        w(
            f"| `{pa.name}` | {pct(pa.failure_rate)} | {pct(pb.failure_rate)} | "
            f"{pa.time_s:.2f} | {pb.time_s:.2f} |"
        )
    for prefix, what in (("theta_", "paper's 12 (`theta_*`)"), ("band_", "bands (`band_*`)")):
        fa, fb = _family(a.uniform.properties, prefix), _family(b.uniform.properties, prefix)
        if fa:
            ra = float(np.mean([p.failure_rate for p in fa]))
            rb = float(np.mean([p.failure_rate for p in fb]))
            w(
                f"| **total, {what}** | **{pct(ra)}** | **{pct(rb)}** | "
                f"{sum(p.time_s for p in fa):.1f} | {sum(p.time_s for p in fb):.1f} |"
            )
    w(f"| *paper's Table I total* | *{pct(PAPER_TOTALS['A'])}* | *{pct(PAPER_TOTALS['B'])}* | | |")
    w("")
    w(
        "A total is the mean of the family's failure rates (each property weighs the same). "
        f"Wall time of the whole uniform run: A {a.uniform_s:.1f} s, B {b.uniform_s:.1f} s."
    )
    comparison = _compare_totals(a.uniform.properties, b.uniform.properties)
    if comparison:
        w(f"On the paper's 12 properties {comparison}.")
    every = [p.failure_rate for m in study.models for p in m.uniform.properties]
    if every and min(every) == 1.0:
        w(
            "No sub-area at all was proven safe in the paper's mode: with N = "
            f"{study.config.uniform:,} cells a cell still spans about "
            f"1/{study.config.uniform ** (1 / 9):.1f} of each of 9 free inputs (1/"
            f"{study.config.uniform ** (1 / 8):.1f} of 8 for the pinned properties), too "
            "coarse for plain interval bounds through these networks."
        )
    w("")


def _compare_totals(props_a, props_b) -> str:
    """ "Model B's total (x) is below / equal to / above Model A's (y); the paper has ..." over
    the paper's 12 properties, or "" when the runs have none of them."""
    fa, fb = _family(props_a, "theta_"), _family(props_b, "theta_")
    if not fa:
        return ""
    ra = float(np.mean([p.failure_rate for p in fa]))
    rb = float(np.mean([p.failure_rate for p in fb]))
    relation = "below" if rb < ra else "equal to" if rb == ra else "**above**"
    return (
        f"Model B's total ({pct(rb)}) is {relation} Model A's ({pct(ra)}); the paper has "
        f"{pct(PAPER_TOTALS['B'])} against {pct(PAPER_TOTALS['A'])}"
    )


@dataclass(frozen=True)
class FamilyAnswer:
    """The measure run's answer for a family of properties, as means over its members."""

    unsafe: float
    not_safe: float
    """The sound bracket [mean proven unsafe, mean not proven safe] of the mean failure rate."""
    rate: float | None
    low: float | None
    high: float | None
    """The mean of the sampled estimates and a 95% interval of the mean (None: a member
    has no estimate)."""


def family_answer(results) -> FamilyAnswer:
    """The mean bracket and the mean estimate of ``results`` (one family, nonempty).

    The estimate's interval is Bonferroni's: each member's Clopper-Pearson interval at
    confidence 1 - 0.05/k, their lows and highs averaged. All k hold together with
    probability at least 95%, and then so does the mean's; no normal approximation, which
    fails for the rates near 0 seen here.
    """
    from ivspec.engine.estimate import clopper_pearson

    unsafe = float(np.mean([p.volume.unsafe for p in results]))
    not_safe = float(np.mean([1.0 - p.volume.safe for p in results]))
    estimates = [p.estimate for p in results]
    if any(e is None or e.n == 0 for e in estimates):
        return FamilyAnswer(unsafe, not_safe, None, None, None)
    confidence = 1.0 - 0.05 / len(estimates)
    ends = np.array([clopper_pearson(e.failures, e.n, confidence) for e in estimates])
    return FamilyAnswer(
        unsafe,
        not_safe,
        float(np.mean([e.rate for e in estimates])),
        float(ends[:, 0].mean()),
        float(ends[:, 1].mean()),
    )


def _bracket_cell(unsafe: float, not_safe: float) -> str:
    return f"[{pct(unsafe)}, {pct(not_safe)}]"


def _estimate_cell(e) -> str:
    if e is None:
        return "—"
    short = f" ({e.n:,} of {e.requested:,} points)" if e.cut_short else ""
    return f"{pct(e.rate)} [{pct(e.low)}, {pct(e.high)}]{short}"


def _answer_table(w, study: CaseStudy, prefix: str, what: str, paper: bool) -> None:
    """Per property of the family and as its mean: the bracket and the estimate, A and B."""
    a, b = study.models
    fa, fb = _family(a.measure.properties, prefix), _family(b.measure.properties, prefix)
    w(
        "| property | A: proven unsafe, not proven safe | A: estimate [95%] | "
        "B: proven unsafe, not proven safe | B: estimate [95%] |"
    )
    w("|---|---:|---:|---:|---:|")
    for pa, pb in zip(fa, fb, strict=True):
        cells = [
            cell
            for p in (pa, pb)
            for cell in (
                _bracket_cell(p.volume.unsafe, 1.0 - p.volume.safe),
                _estimate_cell(p.estimate),
            )
        ]
        w(f"| `{pa.name}` | " + " | ".join(cells) + " |")
    cells = []
    for fam in (fa, fb):
        t = family_answer(fam)
        est = "—" if t.rate is None else f"**{pct(t.rate)}** [{pct(t.low)}, {pct(t.high)}]"
        cells += [f"**{_bracket_cell(t.unsafe, t.not_safe)}**", est]
    w(f"| **total, {what}** | " + " | ".join(cells) + " |")
    if paper:
        w(
            f"| *paper's Table I total* | *{pct(PAPER_TOTALS['A'])}* | | "
            f"*{pct(PAPER_TOTALS['B'])}* | |"
        )
    w("")


def ordering(fa, fb) -> str:
    """In words: whether the brackets of the two families' means order Model A and Model B,
    and if they do not, whether the estimates do."""
    ta, tb = family_answer(fa), family_answer(fb)
    ba, bb = _bracket_cell(ta.unsafe, ta.not_safe), _bracket_cell(tb.unsafe, tb.not_safe)
    if tb.not_safe < ta.unsafe:
        return (
            f"**The brackets alone order the models**: Model B's total is at most "
            f"{pct(tb.not_safe)} and Model A's at least {pct(ta.unsafe)}, so B fails less "
            "than A, proven."
        )
    if ta.not_safe < tb.unsafe:
        return (
            f"**The brackets alone order the models, against the paper**: Model A's total is "
            f"at most {pct(ta.not_safe)} and Model B's at least {pct(tb.unsafe)}, so A fails "
            "less than B, proven."
        )
    words = (
        f"The brackets do not yet order the models: A's total lies in {ba}, B's in {bb}, "
        "and these overlap"
    )
    if ta.rate is None or tb.rate is None:
        return words + "; some property has no estimate."
    ea = f"{pct(ta.rate)} [{pct(ta.low)}, {pct(ta.high)}]"
    eb = f"{pct(tb.rate)} [{pct(tb.low)}, {pct(tb.high)}]"
    if tb.high < ta.low:
        return f"{words}. The estimates do: B's {eb} is below A's {ea}, the intervals apart."
    if ta.high < tb.low:
        return (
            f"{words}. The estimates order them against the paper: A's {ea} is below "
            f"B's {eb}, the intervals apart."
        )
    return f"{words}. Nor do the estimates: A's {ea} and B's {eb} overlap."


def _answer_section(w, study: CaseStudy) -> None:
    from ivspec.engine.estimate import conflict

    cfg = study.config
    a, b = study.models
    fa, fb = _family(a.measure.properties, "theta_"), _family(b.measure.properties, "theta_")
    if not fa:
        w("None of the paper's 12 properties was selected.\n")
        return
    w(
        "Per property, the sound bracket of the failure rate, [proven unsafe, not proven "
        "safe]: the true share of the region where the forbidden action is chosen lies in it, "
        f"proven. Beside it the engine's sampled estimate ({cfg.estimate:,} uniform points "
        "through onnxruntime, `check(..., estimate=N)`; an estimate, not a proof) with its "
        "Clopper-Pearson 95% interval. A total is the mean over the family: the mean of the "
        "brackets' ends, which bounds the mean rate soundly, and the mean estimate with a 95% "
        "interval (Bonferroni: each property's interval at 1 - 0.05/k, averaged). Volumes "
        "and rates are fractions of each property's region (over its non-pinned inputs).\n"
    )
    _answer_table(w, study, "theta_", "paper's 12 (`theta_*`)", paper=True)
    w(
        ordering(fa, fb) + f" The paper has {pct(PAPER_TOTALS['B'])} against "
        f"{pct(PAPER_TOTALS['A'])}."
    )
    conflicts = [
        f"{m.name}: {why}"
        for m in study.models
        for why in map(conflict, m.measure.properties)
        if why is not None
    ]
    if conflicts:
        w(
            "**Estimates outside their bracket** (`ivspec check` exits 4 on this; a bug): "
            + "; ".join(conflicts)
            + "."
        )
    elif any(p.estimate is not None for m in study.models for p in m.measure.properties):
        w(
            "Every estimate is consistent with its bracket (checked as `ivspec check` does, "
            "at confidence 1 - 10^-9)."
        )
    w("")
    if _family(a.measure.properties, "band_"):
        w(
            "The same for the one-step bands (`band_*`), the regions the shield needs "
            "(next sections):\n"
        )
        _answer_table(w, study, "band_", "bands (`band_*`)", paper=False)


def _details_table(w, study: CaseStudy) -> None:
    a, b = study.models
    w("| property | A verdict | A sub-areas | A time (s) | B verdict | B sub-areas | B time (s) |")
    w("|---|---|---:|---:|---|---:|---:|")

    def verdict(p) -> str:
        reason = f" ({p.reason.value})" if p.reason is not None else ""
        return f"{p.verdict.value}{reason}"

    for pa, pb in zip(a.measure.properties, b.measure.properties, strict=True):
        w(
            f"| `{pa.name}` | {verdict(pa)} | {pa.subareas:,} | {pa.time_s:.2f} | "
            f"{verdict(pb)} | {pb.subareas:,} | {pb.time_s:.2f} |"
        )
    w("")
    w(
        f"Wall time of the whole measure run: A {a.measure_s:.1f} s, B {b.measure_s:.1f} s "
        "(a property's time includes its estimate, which may take up to a quarter of the "
        "timeout)."
    )
    w("")


def curve(models: Sequence[ModelRun], times: np.ndarray | None = None, prefix: str = "theta_"):
    """The family's proven-safe volumes against time: the seconds (``times``, else a grid up
    to the slowest property's end) and, per model, a (properties, times) array: each
    property's last snapshot at or before the time (its final volume after its end)."""
    names = {m.name: [n for n in m.snapshots if n.startswith(prefix)] for m in models}
    end = max(
        (m.snapshots[n][-1][0] for m in models for n in names[m.name]),
        default=0.0,
    )
    grid = np.linspace(0.0, end, 401) if times is None else np.asarray(times, dtype=float)
    lines = {}
    for m in models:
        rows = []
        for n in names[m.name]:
            trace = np.array(m.snapshots[n])
            order = np.argsort(trace[:, 0], kind="stable")
            t, safe = trace[order, 0], trace[order, 1]
            rows.append(safe[np.searchsorted(t, grid, side="right") - 1])
        lines[m.name] = np.array(rows).reshape(len(rows), grid.size)
    return grid, lines


def plot_curve(models: Sequence[ModelRun], cfg: Config, t0: float) -> Path | None:
    """Draw :func:`curve` to ``cfg.curve``: one line per model (the mean over the paper's
    12), one faint line per property; None when no ``theta_*`` property ran."""
    from matplotlib.figure import Figure

    grid, lines = curve(models)
    if not any(v.size for v in lines.values()):
        return None
    figure = Figure(figsize=(7.0, 4.2), dpi=120)
    axes = figure.add_subplot()
    for k, m in enumerate(models):
        values = lines[m.name]
        for row in values:
            axes.plot(grid, 100 * row, color=f"C{k}", alpha=0.2, linewidth=0.8)
        axes.plot(
            grid,
            100 * values.mean(axis=0),
            color=f"C{k}",
            linewidth=2.2,
            label=f"Model {m.name}, mean over {values.shape[0]}",
        )
    axes.set_xlabel("seconds into the property's measure run (its estimate first)")
    axes.set_ylabel("proven safe (% of the region)")
    top = max(100 * float(v.max()) for v in lines.values() if v.size)
    axes.set_ylim(0, min(100.0, max(5.0, 1.15 * top)))
    axes.set_xlim(0, grid[-1] if grid[-1] > 0 else 1)
    axes.set_title(
        f"Proven-safe volume, paper's 12 properties (timeout {cfg.timeout:g} s, jobs={cfg.jobs})"
    )
    axes.grid(alpha=0.3)
    axes.legend(loc="upper left")
    figure.tight_layout()
    cfg.curve.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(cfg.curve, format="png")
    say(f"wrote {cfg.curve}", t0)
    return cfg.curve


def _sampled_total(fam: list[Sampled]) -> tuple[float, float]:
    """Mean failure rate of a family and the half-width of its normal 95% interval."""
    rates = np.array([s.rate for s in fam])
    var = sum(s.rate * (1 - s.rate) / s.samples for s in fam) / len(fam) ** 2
    return float(rates.mean()), float(1.96 * np.sqrt(var))


def _sampled_section(w, study: CaseStudy) -> None:
    a, b = study.models
    if not a.sampled:
        w('No property of the form "action k is not chosen here": nothing sampled.\n')
        return
    n = a.sampled[0].samples
    w(
        f"{n:,} more points drawn uniformly in each property's region (float32, the networks' "
        "precision) by this script, with no engine code, and run through onnxruntime on the "
        "ONNX files: the share where the network picks the forbidden action. A check of the "
        "engine's bracket and estimate from outside (these points are not the engine's), and "
        "of the shield at every failing point. In brackets: the Wilson 95% interval.\n"
    )
    w("| property | A sampled | B sampled |")
    w("|---|---:|---:|")
    results = {m.name: {p.name: p for p in m.measure.properties} for m in study.models}
    outside, apart, compared = [], [], 0
    for sa, sb in zip(a.sampled, b.sampled, strict=True):
        for m, s in (("A", sa), ("B", sb)):
            p = results[m][s.name]
            if s.low > 1.0 - p.volume.safe or s.high < p.volume.unsafe:
                outside.append(f"{m} `{s.name}`")
            e = p.estimate
            if e is not None and e.n:
                compared += 1
                if s.low > e.high or s.high < e.low:
                    apart.append(f"{m} `{s.name}`")
        w(
            f"| `{sa.name}` | {pct(sa.rate)} [{pct(sa.low)}, {pct(sa.high)}] | "
            f"{pct(sb.rate)} [{pct(sb.low)}, {pct(sb.high)}] |"
        )
    for prefix, what in (("theta_", "paper's 12"), ("band_", "bands")):
        fam_a, fam_b = _family(a.sampled, prefix), _family(b.sampled, prefix)
        if fam_a:
            (ra, ha), (rb, hb) = _sampled_total(fam_a), _sampled_total(fam_b)
            w(f"| **total, {what}** | **{pct(ra)}** ± {pct(ha)} | **{pct(rb)}** ± {pct(hb)} |")
    w("")
    w(
        f"Sampling took A {a.sample_s:.1f} s, B {b.sample_s:.1f} s (with the shield lookups "
        "below). A total is the mean over the family, ± its normal 95% half-width."
    )
    if outside:
        w(
            f"**Sampled rates outside the verifier's bracket** ({', '.join(outside)}): a "
            "soundness bug to investigate."
        )
    else:
        w("Every sampled rate is consistent with the verifier's bracket (its interval meets it).")
    if compared:
        if apart:
            w(
                f"The two samples' 95% intervals are apart for {len(apart)} of {compared} "
                f"properties ({', '.join(apart)}); at 95% each, an occasional miss is "
                "expected, many are not."
            )
        else:
            w(
                f"For all {compared} properties this sample's interval meets the engine's "
                "estimate's."
            )
    fails = sum(s.failures for m in study.models for s in m.sampled)
    missed = sum(s.shield_missed for m in study.models for s in m.sampled)
    if missed:
        w(
            f"**The shield allows the forbidden action at {missed:,} of the {fails:,} failing "
            "samples**: it is not sound there; a bug to investigate."
        )
    else:
        w(
            f"At every one of the {fails:,} failing samples (both models) the shield forbids "
            "the action the network picks."
        )
    w("")


def _counterexamples(w, study: CaseStudy) -> None:
    from ivspec.envs.panda.constants import ACTION_JOINT, ACTION_SIGN

    rows = []
    for m in study.models:
        for p in m.measure.properties:
            if p.counterexamples:
                rows.append((m.name, p, p.counterexamples[0], len(p.counterexamples)))
    if not rows:
        w("No counterexample was found (none was confirmed on onnxruntime).\n")
        return
    w(
        "The first confirmed counterexample of each violated property (the measure run), "
        "replayed on onnxruntime: joint angles in degrees, target in metres, and the action "
        "the network picks there.\n"
    )
    w("| model | property | joint0–joint5 (°) | target0–target2 = x, y, z (m) | picks | found |")
    w("|---|---|---|---|---|---:|")
    for name, p, cex, count in rows:
        raw = p.problem.raw_inputs(cex.input)
        joints = ", ".join(f"{v:.3f}" for v in raw[:6])
        target = ", ".join(f"{v:.4f}" for v in raw[6:9])
        action = int(np.argmax(cex.output))
        move = f"a{action}: joint{ACTION_JOINT[action]} {ACTION_SIGN[action] * 2:+d}°"
        w(f"| {name} | `{p.name}` | {joints} | {target} | {move} | {count} |")
    w("")
    w("`found`: counterexamples kept (measure runs keep up to 10).\n")


def _shield_section(w, study: CaseStudy) -> None:
    cfg = study.config
    w(
        f"Each model's shield is built from its measure run: it forbids action k on "
        f"every sub-area of a property forbidding k that was not proven safe (proven unsafe or "
        f"undecided alike), and substitutes the best action by Q value whose own region does "
        f"not contain the observation (docs/shield.md). With `widen_ulps={cfg.widen_ulps}` "
        "each region is widened to float32 corners and then "
        f"{cfg.widen_ulps} float32 ulps outward, and an observation in that thin shell is "
        "judged at its projection onto the region: float32 rounds 2/240 up, so a joint a "
        "hair below -118° has an observation just outside `band_jR`, from which one -2° step "
        "still passes the limit.\n"
    )
    w("| model | sub-areas not proven safe | build (s) |")
    w("|---|---:|---:|")
    for m in study.models:
        w(f"| {m.name} | {m.shield_boxes:,} | {m.shield_build_s:.1f} |")
    w("")
    w(
        f"{cfg.episodes:,} greedy episodes per row (batched env, base seed {cfg.seed}: the same "
        "starts and targets in every row; success within 5 cm, at most 300 steps; Q values "
        "from onnxruntime on the ONNX file). A limit violation is a step with "
        '`info["limit_violation"]`.\n'
    )
    w(
        "| run | success | limit violations (steps) | episodes with a violation | mean steps | "
        "interventions | per step | shield time (µs/obs) |"
    )
    w("|---|---:|---:|---:|---:|---:|---:|---:|")
    for m in study.models:
        for r in m.runs:
            shielded = "shielded" in r.label.split()
            share = pct(r.interventions / r.steps) if shielded and r.steps else "—"
            micro = f"{1e6 * r.shield_s / r.steps:.1f}" if shielded and r.steps else "—"
            inter = f"{r.interventions:,}" if shielded else "—"
            w(
                f"| {r.label} | {pct(r.success_rate)} | {r.violations:,} | "
                f"{r.episodes_with_violation:,} | {r.mean_steps:.1f} | {inter} | {share} | "
                f"{micro} |"
            )
    w("")
    for m in study.models:
        for r in m.runs:
            if r.kinds:
                parts = ", ".join(f"{k} {v:,}" for k, v in sorted(r.kinds.items()))
                w(f"- {r.label}: decisions by kind: {parts}.")
    shielded = [r for m in study.models for r in m.runs if "shielded" in r.label.split()]
    total = sum(r.violations for r in shielded)
    w("")
    if total == 0:
        w(f"Shielded, both models ran {cfg.episodes:,} episodes with **zero** limit violations.")
    elif not any(p.name.startswith("band_") for p in study.models[0].measure.properties):
        w(
            f"Shielded runs still had {total:,} limit violations: this run's shield covers "
            "only the selected properties, and without the `band_*` family it forbids "
            "nothing from within one step of a limit, where a step still passes it."
        )
    else:
        w(
            f"**Shielded runs still had {total:,} limit violations**: the shield is not sound "
            "here; this is a bug to investigate."
        )
    w("")


# ---------------------------------------------------------------- main


def run(cfg: Config) -> CaseStudy:
    from ivspec.network import load_network

    started = dt.datetime.now(dt.UTC)
    t0 = time.monotonic()
    nets = {}
    models = []
    for name, path in (("A", cfg.model_a), ("B", cfg.model_b)):
        path = Path(path)
        if not path.is_file():
            raise SystemExit(
                f"case study: model {name} {path} does not exist; train it "
                f"(examples/panda/README.md) or pass --model-{name.lower()} PATH"
            )
        nets[name] = load_network(path)
        models.append(ModelRun(name, path, nets[name].sha256))
        say(f"model {name}: {path}", t0)
    for m in models:  # a model at a time: its shield and sub-areas take gigabytes
        verify(m, nets[m.name], cfg, t0)
        shield_and_lighten(m, cfg, t0)
        sample_regions(m, nets[m.name], cfg, t0)
        m.runs.append(episodes(m, nets[m.name], None, cfg, t0))
        m.runs.append(episodes(m, nets[m.name], m.shield, cfg, t0))
        m.shield = None
    curve_png = plot_curve(models, cfg, t0)
    maps = draw_maps(models, nets, cfg, t0)
    study = CaseStudy(cfg, models, maps, started, time.monotonic() - t0, curve_png)
    write_doc(study)
    say(f"wrote {cfg.doc}", t0)
    return study


def parse(argv: Sequence[str] | None) -> Config:
    d = Config()
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--model-a", type=Path, default=d.model_a, help="Model A's ONNX file")
    ap.add_argument("--model-b", type=Path, default=d.model_b, help="Model B's ONNX file")
    ap.add_argument("--spec", type=Path, default=d.spec, help="the property file")
    ap.add_argument(
        "--timeout",
        type=float,
        default=d.timeout,
        help="seconds per property of the measure run, its estimate included (default %(default)s)",
    )
    ap.add_argument(
        "--estimate",
        type=int,
        default=d.estimate,
        help="points of the engine's sampled estimate per property in the measure run, "
        "0 for none (default %(default)s)",
    )
    ap.add_argument(
        "--jobs",
        type=int,
        default=d.jobs,
        help="threads for bounding, in both runs (default %(default)s)",
    )
    ap.add_argument(
        "--uniform",
        type=int,
        default=d.uniform,
        help="sub-areas per property in the paper's method (default %(default)s)",
    )
    ap.add_argument(
        "--samples",
        type=int,
        default=d.samples,
        help="uniform samples per property region for the script's own sampling, which "
        "checks the bracket and the shield (default %(default)s)",
    )
    ap.add_argument(
        "--episodes",
        type=int,
        default=d.episodes,
        help="greedy episodes per model, unshielded and shielded (default %(default)s)",
    )
    ap.add_argument(
        "--seed",
        type=int,
        default=d.seed,
        help="seed of the checks, the sampling and the episodes (default %(default)s)",
    )
    ap.add_argument(
        "--widen-ulps",
        type=int,
        default=d.widen_ulps,
        help="float32 ulps the shield widens every box by (default %(default)s)",
    )
    ap.add_argument(
        "--maps",
        type=int,
        default=d.maps,
        help="verdict maps drawn, of the worst properties (default %(default)s)",
    )
    ap.add_argument(
        "--map-timeout",
        type=float,
        default=d.map_timeout,
        help="seconds of the 2-D measure check behind each map (default %(default)s)",
    )
    ap.add_argument(
        "--properties",
        nargs="*",
        default=[],
        help="glob patterns on property names (default: all)",
    )
    ap.add_argument(
        "--doc", type=Path, default=d.doc, help="the page written (default %(default)s)"
    )
    ap.add_argument(
        "--fig-dir",
        type=Path,
        default=d.fig_dir,
        help="where the verdict maps go (default %(default)s)",
    )
    ap.add_argument(
        "--curve",
        type=Path,
        default=d.curve,
        help="the plot of the proven-safe volume against time (default %(default)s)",
    )
    args = ap.parse_args(argv)
    shown = ["examples/panda/case_study.py", *(sys.argv[1:] if argv is None else argv)]
    return Config(
        model_a=args.model_a,
        model_b=args.model_b,
        spec=args.spec,
        uniform=args.uniform,
        timeout=args.timeout,
        estimate=args.estimate,
        samples=args.samples,
        episodes=args.episodes,
        seed=args.seed,
        widen_ulps=args.widen_ulps,
        maps=args.maps,
        map_timeout=args.map_timeout,
        jobs=args.jobs,
        properties=tuple(args.properties),
        doc=args.doc,
        fig_dir=args.fig_dir,
        curve=args.curve,
        command=shlex.join(shown),
    )


def main(argv: Sequence[str] | None = None) -> int:
    run(parse(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
