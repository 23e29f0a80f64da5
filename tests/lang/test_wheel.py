"""A non-editable wheel carries the grammar where the parser looks for it."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile

import pytest

from tests.lang.helpers import REPO


def test_the_wheel_contains_a_loadable_grammar(tmp_path):
    try:
        import hatchling  # noqa: F401
    except ImportError:  # pinned in the dev extras; missing only outside `make test`
        pytest.fail("hatchling is missing: install ivspec[dev] (constraints/dev.txt pins it)")
    src = tmp_path / "src"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(
        ".venv", ".git", "__pycache__", "*.onnx", "bench", "examples", ".pytest_cache",
        ".hypothesis", "build", "dist"))  # fmt: skip
    out = tmp_path / "wheel"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
         "-w", str(out), str(src)],
        check=True, capture_output=True, timeout=240,
    )  # fmt: skip
    (wheel,) = out.glob("ivspec-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        assert "ivspec/grammar/ivspec.lark" in zf.namelist()
        grammar = zf.read("ivspec/grammar/ivspec.lark").decode("utf-8")
        zf.extractall(tmp_path / "site")
    assert grammar == (REPO / "grammar" / "ivspec.lark").read_text(encoding="utf-8")
    # import the unpacked wheel (not the checkout) and parse with its packaged grammar
    code = (
        "import ivspec.lang.parser as p, pathlib;"
        "assert 'site' in p.__file__, p.__file__;"
        "print(p.parse_ast('inputs x[2] in [0, 1]').statements[0].groups[0].name)"
    )
    env = {"PYTHONPATH": str(tmp_path / "site")}
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, env=env, timeout=120)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "x"
