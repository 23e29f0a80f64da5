"""The CI examples in ``examples/ci`` run as written, on a copy of the quickstart example.

Their ``ivspec`` commands are executed (not only read), so a renamed flag or a changed exit
code breaks this test instead of a user's pipeline. The quickstart spec has one VIOLATED
property, so each check step must exit 1 and still write its reports.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CI = REPO / "examples" / "ci"
QUICK = REPO / "examples" / "quickstart"
BIN = Path(sys.executable).parent


def workflow_commands(path: Path) -> list[str]:
    """The shell commands of a workflow's ``run:`` steps, folded blocks (``run: >``) joined
    with spaces as YAML folds them (enough YAML for this file)."""
    lines = path.read_text().splitlines()
    commands = []
    for i, line in enumerate(lines):
        key = line.strip()
        if not key.startswith(("run:", "- run:")):
            continue
        value = key.split("run:", 1)[1].strip()
        if value not in (">", "|"):
            commands.append(value)
            continue
        indent = len(line) - len(line.lstrip())
        block = []
        for following in lines[i + 1 :]:
            if following.strip() and len(following) - len(following.lstrip()) <= indent:
                break
            block.append(following.strip())
        commands.append((" " if value == ">" else "\n").join(b for b in block if b))
    return commands


def pre_commit_entries(path: Path) -> dict[str, str]:
    """``id -> entry`` of a pre-commit config's hooks."""
    entries, current = {}, None
    for line in path.read_text().splitlines():
        key = line.strip()
        if key.startswith("- id:"):
            current = key.split(":", 1)[1].strip()
        elif key.startswith("entry:") and current:
            entries[current] = key.split(":", 1)[1].strip()
    return entries


@pytest.fixture
def project(tmp_path: Path) -> Path:
    """A user's repository as the examples expect it: ``models/policy.onnx``, ``specs/``."""
    (tmp_path / "models").mkdir()
    (tmp_path / "specs").mkdir()
    shutil.copy(QUICK / "model.onnx", tmp_path / "models" / "policy.onnx")
    shutil.copy(QUICK / "props.ivs", tmp_path / "specs" / "props.ivs")
    return tmp_path


def shell(command: str, cwd: Path, **env: str) -> subprocess.CompletedProcess:
    environ = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}", **env}
    return subprocess.run(
        ["bash", "-c", command], cwd=cwd, env=environ, capture_output=True, text=True, timeout=300
    )


def test_github_workflow_steps_run_and_write_their_reports(project: Path) -> None:
    commands = workflow_commands(CI / "ivspec.yml")
    assert commands[0].startswith("python -m pip install ivspec")
    lint, check = commands[1:]
    done = shell(lint, project, MODEL="models/policy.onnx", SPECS="specs")
    assert done.returncode == 0, done.stderr
    done = shell(check, project, MODEL="models/policy.onnx", SPECS="specs", CI="true")
    assert done.returncode == 1, done.stdout + done.stderr  # one VIOLATED property
    report = json.loads((project / "ivspec-report.json").read_text())
    verdicts = sorted(p["verdict"] for p in report["properties"])
    assert verdicts == ["verified"] * 3 + ["violated"]
    cases = ET.parse(project / "ivspec-junit.xml").getroot().iter("testcase")
    assert len(list(cases)) == len(report["properties"])
    assert (project / "ivspec-counterexamples.csv").read_text().count("\n") >= 2


def test_pre_commit_hooks_run_as_configured(project: Path) -> None:
    entries = pre_commit_entries(CI / "pre-commit-config.yaml")
    assert set(entries) == {"ivspec-lint", "ivspec-check"}
    done = shell(f"{entries['ivspec-lint']} specs/props.ivs", project)
    assert done.returncode == 0, done.stderr
    done = shell(entries["ivspec-check"], project)
    assert done.returncode == 1 and "1 violated" in done.stdout, done.stdout + done.stderr


def test_git_hook_lints_staged_specs_and_checks(project: Path) -> None:
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    hook = CI / "pre-commit"
    assert os.access(hook, os.X_OK), "examples/ci/pre-commit should be executable"
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run([*git, "init", "-q"], cwd=project, check=True)
    subprocess.run([*git, "add", "specs/props.ivs"], cwd=project, check=True)
    done = shell(str(hook), project, IVSPEC=str(BIN / "ivspec"))
    assert done.returncode == 1 and "1 violated" in done.stdout, done.stdout + done.stderr
    # a staged spec that does not parse stops the hook at the lint, exit 3
    (project / "specs" / "bad.ivs").write_text("property p:\n  forall x in [0, 1]: y[0] >\n")
    subprocess.run([*git, "add", "specs/bad.ivs"], cwd=project, check=True)
    done = shell(str(hook), project, IVSPEC=str(BIN / "ivspec"))
    assert done.returncode == 3 and "bad.ivs:2:" in done.stderr, done.stdout + done.stderr
