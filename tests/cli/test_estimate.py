"""The sampled estimate in the reports and on the command line: --estimate, exit 4."""

from __future__ import annotations

import dataclasses
import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import jsonschema
import pytest

from ivspec.cli.check import exit_code
from ivspec.engine import estimate as est
from ivspec.engine.result import Report, Verdict
from ivspec.report import junit_xml, property_line, report_dict, table, vnncomp_result
from tests.cli import reports

SCHEMA = json.loads((Path(__file__).parents[2] / "docs" / "report.schema.json").read_text())


@pytest.fixture(scope="module")
def net():
    return reports.network()


@pytest.fixture(scope="module")
def estimated(net) -> Report:
    """The mixed report, its first two properties with estimates (the second cut short)."""
    base = reports.mixed_report(net)
    first, second, third = base.properties
    return dataclasses.replace(
        base,
        properties=(
            dataclasses.replace(first, estimate=est.estimate_of(0, 100_000, 100_000)),
            dataclasses.replace(second, estimate=est.estimate_of(6_000, 10_000, 100_000)),
            third,
        ),
    )


def test_table_has_an_estimate_column_only_when_there_is_one(net, estimated):
    assert "estimate" not in table(reports.mixed_report(net))
    lines = table(estimated).splitlines()
    assert re.search(r"fail rate  sampled estimate \(95%\) +sub-areas", lines[0])
    assert re.search(r"  0%  0% \[0%, 0\.00369%\] +1  ", lines[2])
    assert re.search(r"  60\.0% \[59\.\d%, 61\.\d%\] n=10,000 +7  ", lines[3])
    assert re.search(r"10\.0%  +12,345  60\.0s$", lines[4])  # no estimate: an empty cell
    assert len({len(line) for line in lines[:2]}) == 1  # the rule under the header fits


def test_lines_junit_and_json_label_the_estimate(estimated):
    first, second, third = estimated.properties
    assert property_line(first).endswith(
        "; sampled estimate 0% [0%, 0.00369%] (95%, 0 of 100,000 points)"
    )
    assert "(95%, 6,000 of 10,000 points, cut short: 100,000 asked); counterexample" in (
        property_line(second)
    )
    assert "estimate" not in property_line(third)
    cases = ET.fromstring(junit_xml(estimated)).findall("testsuite/testcase")
    out = [c.find("system-out").text for c in cases]
    assert "failure rate ESTIMATE (sampled, not proven): 0% [0%, 0.00369%], 95% " in out[0]
    assert "clopper-pearson interval, 0 of 100,000 points" in out[0]
    assert "ESTIMATE" not in out[2]
    data = report_dict(estimated)
    jsonschema.validate(data, SCHEMA)
    assert data["report_version"] == 2
    written = data["properties"][1]["estimate"]
    assert written == {
        "kind": "sampled",
        "n": 10_000,
        "requested": 100_000,
        "failures": 6_000,
        "rate": 0.6,
        "low": second.estimate.low,
        "high": second.estimate.high,
        "confidence": 0.95,
        "method": "clopper-pearson",
    }
    assert data["properties"][2]["estimate"] is None
    assert vnncomp_result(estimated) == vnncomp_result(Report(estimated.properties[1:2], ""))
    broken = report_dict(estimated)
    del broken["properties"][0]["estimate"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(broken, SCHEMA)


def test_an_estimate_outside_its_bracket_exits_4(estimated):
    verified = estimated.properties[0]  # bracket [0, 0]
    forged = dataclasses.replace(verified, estimate=est.estimate_of(40, 1000, 1000))
    assert exit_code(Report((forged,), "")) == 4
    assert exit_code(Report((verified,), "")) == 0
    assert exit_code(Report(estimated.properties, "")) == 1


def test_measure_mode_estimates_by_default_and_decide_mode_does_not(cli, model, props, tmp_path):
    report = tmp_path / "r.json"
    call = cli("check", model, props, "-p", "far_*", "--mode", "measure", "--json", report)
    assert call.code == 0
    assert "sampled estimate (95%)" in call.out
    assert "; sampled estimate 0% [0%, 0.00369%] (95%, 0 of 100,000 points)" in call.err
    data = json.loads(report.read_text())
    jsonschema.validate(data, SCHEMA)
    assert [p["estimate"]["n"] for p in data["properties"]] == [100_000, 100_000]
    call = cli("check", model, props, "-p", "far_*", "--json", report)
    assert call.code == 0 and "estimate" not in call.out + call.err
    assert [p["estimate"] for p in json.loads(report.read_text())["properties"]] == [None, None]


def test_the_estimate_flag(cli, model, props, tmp_path):
    junit = tmp_path / "r.xml"
    call = cli("check", model, props, "-p", "far_left*", "--estimate", "500", "--junit", junit)
    assert call.code == 0 and "(95%, 0 of 500 points)" in call.err
    assert "ESTIMATE (sampled, not proven)" in junit.read_text()
    off = cli("check", model, props, "-p", "far_left*", "--mode", "measure", "--estimate", "0")
    assert off.code == 0 and "estimate" not in off.out + off.err


@pytest.mark.parametrize("value", ["-1", "ten", "1.5", "1000000001"])
def test_a_bad_estimate_exits_3(cli, no_engine, model, props, value):
    call = cli("check", model, props, "--estimate", value)
    assert call.code == 3 and "--estimate" in call.err


def test_an_inconsistent_estimate_exits_4_naming_the_property(
    cli, model, props, tmp_path, monkeypatch
):
    def forged(problem, network, options, deadline):  # every point fails: a bug
        return est.estimate_of(options.estimate_points, options.estimate_points, 1000)

    monkeypatch.setattr("ivspec.engine.verify.estimate_for", forged)
    report = tmp_path / "r.json"
    call = cli("check", model, props, "-p", "far_left*", "--estimate", "1000", "--json", report)
    assert call.code == 4
    assert "internal error in ivspec (please report it): property 'far_left_pushes_right'" in (
        call.err
    )
    assert "outside the proven bracket [0, 0]" in call.err
    data = json.loads(report.read_text())  # the reports are still written
    assert data["properties"][0]["verdict"] == Verdict.VERIFIED.value
