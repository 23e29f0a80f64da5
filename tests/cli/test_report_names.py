"""Names in reports: an empty report path is named so, and a property name two specs share
is qualified in every report."""

from __future__ import annotations

import csv
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import jsonschema
import pytest

from ivspec.cli import ExitCode
from ivspec.selection import short_names
from tests.cli.conftest import REPO
from tests.cli.written import VERIFIED, VIOLATED, write

SCHEMA = json.loads((REPO / "docs" / "report.schema.json").read_text())


# --- item 4: an empty report path ----------------------------------------------------------


@pytest.mark.parametrize(
    "flag", ["--json", "--junit", "--counterexamples", "--unsafe-areas", "--vnncomp"]
)
def test_an_empty_report_path_is_named_so(cli, no_engine, model, props, flag):
    call = cli("check", model, props, flag, "")
    assert call.code == ExitCode.BAD_INPUT
    assert f"error[E906]: cannot write '': {flag} was given an empty path" in call.err
    assert "folder" not in call.err


@pytest.mark.parametrize(
    "argv",
    [
        ["plot", "{model}", "{props}", "-p", "centred_stays", "--dims", "pos,vel", "-o", ""],
        ["export", "{props}", "--vnnlib", ""],
        ["evaluate", "{model}", "--json", ""],
    ],
)
def test_other_empty_output_paths(cli, no_engine, model, props, argv):
    call = cli(*[a.format(model=model, props=props) for a in argv])
    assert call.code == ExitCode.BAD_INPUT
    assert "E906" in call.err and "empty path" in call.err


# --- item 5: a property name two specs share -----------------------------------------------


def test_shared_names_are_qualified_in_every_report(cli, model, tmp_path):
    a = write(tmp_path / "a.ivs", VERIFIED)
    b = write(tmp_path / "b.ivs", VIOLATED)
    out = {name: tmp_path / name for name in ("r.json", "r.xml", "c.csv", "v.txt")}
    call = cli(
        "check",
        model,
        a,
        b,
        "--json",
        out["r.json"],
        "--junit",
        out["r.xml"],
        "--counterexamples",
        out["c.csv"],
        "--vnncomp",
        out["v.txt"],
    )
    assert call.code == ExitCode.VIOLATED, call.err
    rows = [line.split()[0] for line in call.out.splitlines()[2:4]]
    assert rows == ["a.ivs::p", "b.ivs::p"]
    data = json.loads(out["r.json"].read_text())
    jsonschema.validate(data, SCHEMA)
    assert [p["name"] for p in data["properties"]] == ["a.ivs::p", "b.ivs::p"]
    assert [Path(p["spec"]).name for p in data["properties"]] == ["a.ivs", "b.ivs"]
    cases = ET.parse(out["r.xml"]).getroot().iter("testcase")
    assert [(c.get("classname"), c.get("name")) for c in cases] == [
        ("a", "a.ivs::p"),
        ("b", "b.ivs::p"),
    ]
    with out["c.csv"].open() as handle:
        assert {row["property"] for row in csv.DictReader(handle)} == {"b.ivs::p"}
    assert out["v.txt"].read_text().startswith("sat\n")  # the VNN-COMP file names none


def test_unshared_names_stay_bare(cli, model, props, tmp_path):
    a = write(tmp_path / "a.ivs", VERIFIED)
    call = cli("check", model, a, props, "--quiet", "--json", tmp_path / "r.json")
    names = [p["name"] for p in json.loads((tmp_path / "r.json").read_text())["properties"]]
    assert names[0] == "p" and "centred_stays" in names, call.err


def test_property_globs_match_bare_and_qualified_names(cli, model, tmp_path):
    a = write(tmp_path / "a.ivs", VERIFIED)
    b = write(tmp_path / "b.ivs", VIOLATED)
    call = cli("check", model, a, b, "-p", "p", "--quiet")
    assert "2 properties" in call.out
    call = cli("check", model, a, b, "-p", "a.ivs::p", "--quiet")
    assert call.code == ExitCode.OK and "1 property: 1 verified" in call.out
    call = cli("check", model, a, b, "-p", "b.ivs::*", "--quiet")
    assert call.code == ExitCode.VIOLATED


def test_the_same_file_twice_is_checked_once(cli, model, tmp_path):
    a = write(tmp_path / "a.ivs", VERIFIED)
    call = cli("check", model, a, tmp_path / "." / "a.ivs", tmp_path, "--quiet")
    assert call.code == ExitCode.OK and "1 property: 1 verified" in call.out


def test_two_files_of_one_name_in_two_folders(cli, model, tmp_path):
    write(tmp_path / "x" / "p.ivs", VERIFIED)
    write(tmp_path / "y" / "p.ivs", VERIFIED)
    call = cli("check", model, tmp_path, "--json", tmp_path / "r.json", "--quiet")
    assert call.code == ExitCode.OK, call.err
    names = [p["name"] for p in json.loads((tmp_path / "r.json").read_text())["properties"]]
    assert names == ["x/p.ivs::p", "y/p.ivs::p"]


def test_short_names():
    assert short_names(["/s/a.ivs", "/s/b.ivs"]) == ["a.ivs", "b.ivs"]
    assert short_names(["/s/x/p.ivs", "/s/y/p.ivs", "q.ivs"]) == ["x/p.ivs", "y/p.ivs", "q.ivs"]
    assert short_names(["<stdin>", "a.ivs"]) == ["<stdin>", "a.ivs"]
