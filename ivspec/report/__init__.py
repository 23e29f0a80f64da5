"""Renderings of a `Report`: a text table, JSON, JUnit XML, VNN-COMP, CSV, .npz and plots.

Every function returns a string or writes a file; none prints.
"""

from ivspec.report.areas import UnsafeAreas, write_unsafe_areas
from ivspec.report.csv_report import counterexamples_csv
from ivspec.report.json_report import REPORT_VERSION, report_dict, report_json
from ivspec.report.junit import junit_xml
from ivspec.report.sources import SourceFile
from ivspec.report.text import property_line, summary_line, table
from ivspec.report.vnncomp import vnncomp_result

__all__ = [
    "REPORT_VERSION",
    "SourceFile",
    "UnsafeAreas",
    "counterexamples_csv",
    "junit_xml",
    "property_line",
    "report_dict",
    "report_json",
    "summary_line",
    "table",
    "vnncomp_result",
    "write_unsafe_areas",
]
