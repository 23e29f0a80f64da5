"""The renderings of a fixed Report: table, lines, JSON (schema), JUnit, VNN-COMP, CSV, .npz."""

from __future__ import annotations

import csv
import io
import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from ivspec.engine.result import Reason, Report, Verdict
from ivspec.report import (
    SourceFile,
    UnsafeAreas,
    counterexamples_csv,
    junit_xml,
    property_line,
    report_dict,
    summary_line,
    table,
    vnncomp_result,
    write_unsafe_areas,
)
from ivspec.report.common import percent
from tests.cli import reports

SCHEMA = json.loads((Path(__file__).parents[2] / "docs" / "report.schema.json").read_text())


@pytest.fixture(scope="module")
def net():
    return reports.network()


@pytest.fixture(scope="module")
def report(net) -> Report:
    return reports.mixed_report(net)


def violated(report: Report):
    return report.properties[1]


def test_table_rows_columns_and_raw_counterexample(report):
    text = table(report)
    lines = text.splitlines()
    assert lines[0].split() == [
        "property",
        "verdict",
        "safe",
        "unsafe",
        "undecided",
        "fail",
        "rate",
        "sub-areas",
        "time",
        "first",
        "counterexample",
        "(raw",
        "units)",
    ]
    assert set(lines[1]) <= {"-", " "}
    assert len(lines) == 2 + 3
    assert re.match(r"always +VERIFIED +100% +0% +0% +0% +1 +0\.01s$", lines[2])
    cex = violated(report).counterexamples[0]
    raw = f"pos={cex.raw_input[0]:.6g}, vel={cex.raw_input[1]:.6g}"
    assert lines[3].startswith("stay_over_left  VIOLATED")
    assert lines[3].endswith(raw)
    # pos is scaled (raw = 2 * network): the table speaks raw units
    assert cex.raw_input[0] == pytest.approx(2 * cex.input[0])
    assert re.search(r"UNKNOWN \(timeout\) +90\.0% +0% +10\.0% +10\.0% +12,345 +60\.0s", lines[4])
    assert "\x1b[" not in text


def test_table_colour_only_when_asked(report):
    coloured = table(report, colour=True)
    assert "\x1b[32mVERIFIED" in coloured and "\x1b[31mVIOLATED" in coloured
    assert re.sub(r"\x1b\[\d+m", "", coloured) == table(report)


def test_lines_and_summary(report):
    line = property_line(report.properties[2], 2, 3)
    assert line == (
        "[3/3] maybe: UNKNOWN (timeout), safe 90.0%, unsafe 0%, undecided 10.0%, "
        "failure rate 10.0%, 12,345 sub-areas, 60.0s"
    )
    assert "; counterexample pos=" in property_line(violated(report), 1, 3)
    assert summary_line(report) == "3 properties: 1 verified, 1 violated, 1 unknown"
    assert summary_line(report, not_run=2).endswith("1 unknown (2 not run)")


@pytest.mark.parametrize(
    "fraction, text",
    [(0, "0%"), (1, "100%"), (1e-9, "<0.1%"), (1 - 1e-9, ">99.9%"), (0.5, "50.0%")],
)
def test_percent_never_rounds_to_a_false_zero_or_one(fraction, text):
    assert percent(fraction) == text


def test_json_validates_and_carries_everything(report, tmp_path):
    spec = tmp_path / "props.ivs"
    spec.write_text("# spec\n")
    names = tuple(r.name for r in report.properties)
    data = report_dict(
        report,
        model=SourceFile("m.onnx", report.model_sha256),
        specs=[SourceFile.read(spec, names)],
    )
    jsonschema.validate(data, SCHEMA)
    assert data["report_version"] == 2
    assert data["model"] == {"path": "m.onnx", "sha256": report.model_sha256}
    assert len(data["specs"][0]["sha256"]) == 64
    assert data["summary"] == {
        "verified": 1,
        "violated": 1,
        "unknown": 1,
        "tolerated": 0,
        "passed": False,
        "not_run": [],
    }
    verdicts = [(p["name"], p["verdict"], p["reason"]) for p in data["properties"]]
    assert verdicts == [
        ("always", "verified", None),
        ("stay_over_left", "violated", None),
        ("maybe", "unknown", "timeout"),
    ]
    bad = data["properties"][1]
    assert bad["spec"] == str(spec) and bad["subareas"] == 7 and bad["unsafe_subareas"] == 3
    assert bad["volume"] == {"safe": 0.25, "unsafe": 0.5, "undecided": 0.25}
    assert bad["input_names"] == ["pos", "vel"]
    for written, cex in zip(bad["counterexamples"], violated(report).counterexamples, strict=True):
        assert np.array_equal(written["input"], cex.input)
        assert np.array_equal(written["raw_input"], cex.raw_input)


def test_json_schema_rejects_a_broken_report(report):
    data = report_dict(report)
    data["properties"][0]["verdict"] = "maybe"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(data, SCHEMA)


def test_junit_parses_with_one_case_per_property(report):
    root = ET.fromstring(junit_xml(report, classnames={"always": "props"}))
    suite = root.find("testsuite")
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors")) == ("3", "1", "1")
    cases = suite.findall("testcase")
    assert [c.get("name") for c in cases] == ["always", "stay_over_left", "maybe"]
    assert cases[0].get("classname") == "props" and cases[1].get("classname") == "ivspec"
    assert cases[0].find("failure") is None and cases[0].find("error") is None
    failure = cases[1].find("failure")
    assert failure.get("message").startswith("VIOLATED at pos=")
    assert "counterexample 2:" in failure.text and "-> left=" in failure.text
    assert cases[2].find("error").get("message") == "UNKNOWN (timeout)"


def test_junit_tolerated_property_passes(net):
    prob = reports.problem("p", [-1, -1], [1, 1], [-1, 1, 0])
    tolerated = reports.result(
        prob,
        Verdict.VIOLATED,
        cex=reports.violations(net, prob),
        safe=0.99,
        unsafe=0.01,
        tolerated=True,
    )
    root = ET.fromstring(junit_xml(Report((tolerated,), net.sha256)))
    case = root.find("testsuite/testcase")
    assert case.find("failure") is None
    assert "(tolerated)" in case.find("system-out").text


def test_vnncomp_sat_replays_and_violates(net, report):
    text = vnncomp_result(report)
    lines = text.splitlines()
    assert lines[0] == "sat"
    pairs = re.findall(r"\((X|Y)_(\d+) ([^()\s]+)\)", text)
    assert [f"{k}_{i}" for k, i, _ in pairs] == ["X_0", "X_1", "Y_0", "Y_1", "Y_2"]
    assert lines[1].startswith("((X_0 ") and lines[2].startswith(" (X_1 ")
    assert text.endswith("))\n")
    x = np.array([float(v) for k, _, v in pairs if k == "X"])
    y = net.run_onnx(x)
    assert np.array_equal(y[0], [float(v) for k, _, v in pairs if k == "Y"])
    assert not violated(report).problem.cases[0].holds(y)[0]


def test_vnncomp_other_answers(report):
    first, _, last = report.properties
    assert vnncomp_result(Report((first,), "")) == "unsat\n"
    assert vnncomp_result(Report((first, last), "")) == "timeout\n"
    other = reports.result(last.problem, Verdict.UNKNOWN, reason=Reason.DEPTH)
    assert vnncomp_result(Report((other,), "")) == "unknown\n"


def test_csv_replays_and_violates(net, report):
    rows = list(csv.DictReader(io.StringIO(counterexamples_csv(report))))
    assert len(rows) == len(violated(report).counterexamples) >= 1
    assert list(rows[0])[:4] == ["property", "case", "raw:pos", "raw:vel"]
    for row in rows:
        assert row["property"] == "stay_over_left"
        x = np.array([float(row["input_0"]), float(row["input_1"])])
        assert float(row["raw:pos"]) == 2 * x[0]
        y = net.run_onnx(x)
        assert np.array_equal(y[0], [float(row[f"output_{j}"]) for j in range(3)])
        assert not violated(report).problem.cases[int(row["case"])].holds(y)[0]


def test_csv_without_counterexamples_has_a_header(report):
    text = counterexamples_csv(Report(report.properties[:1], ""))
    assert text.splitlines() == [
        "property,case,raw:pos,raw:vel,input_0,input_1,output_0,output_1,output_2"
    ]


def test_unsafe_areas_npz(report, tmp_path):
    path = tmp_path / "areas.npz"
    write_unsafe_areas(report, path)
    data = np.load(path)  # no pickle
    assert data["lo"].shape == data["hi"].shape == (4, 2)
    assert data["property"].tolist() == [1, 1, 1, 2]
    assert data["proven"].tolist() == [True, False, True, False]
    assert data["property_names"].tolist() == ["always", "stay_over_left", "maybe"]
    assert data["verdicts"].tolist() == ["verified", "violated", "unknown"]
    assert data["input_names"].tolist() == ["pos", "vel"]
    assert np.array_equal(data["raw_lo"][:, 0], 2 * data["lo"][:, 0])
    assert np.array_equal(UnsafeAreas.from_report(report).case, data["case"])
