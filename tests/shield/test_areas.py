"""UnsafeAreas: the .npz columns from a report to a shield, saved, loaded and validated."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.errors import IvspecError
from ivspec.report.areas import UnsafeAreas
from ivspec.shield import Shield
from tests.shield.helpers import N_IN, N_OUT, never_chosen, pinned_region, quadrants, report, result

REPORT_KEYS = [
    "lo",
    "hi",
    "raw_lo",
    "raw_hi",
    "proven",
    "case",
    "property",
    "property_names",
    "verdicts",
    "input_names",
    "input_scale",
    "input_offset",
    "actions",
    "failure_rate",
    "region_lo",
    "region_hi",
    "region_property",
    "n_outputs",
]
"""The keys of an ``--unsafe-areas`` file, as files written before this type have them."""
SHIELD_KEYS = [
    "lo",
    "hi",
    "proven",
    "property",
    "property_names",
    "actions",
    "region_lo",
    "region_hi",
    "region_property",
    "n_outputs",
]


@pytest.fixture(scope="module")
def two_properties():
    lo, hi = pinned_region(0, 1.0)
    qlo, qhi = quadrants(lo, hi)
    forbids = result(never_chosen("forbids_0", lo, hi, 0), qlo[:2], qhi[:2], 0.5, [True, False])
    other = result(
        never_chosen("no_action", np.zeros(N_IN), np.ones(N_IN), None), qlo[3:], qhi[3:], 0.25
    )
    return report(forbids, other)


def test_a_report_gives_the_file_format_columns(two_properties, tmp_path) -> None:
    areas = UnsafeAreas.from_report(two_properties)
    assert list(areas.arrays()) == REPORT_KEYS
    assert areas.property.tolist() == [0, 0, 1]
    assert areas.proven.tolist() == [True, False, False]
    assert areas.actions.tolist() == [0, -1]
    assert areas.property_names.tolist() == ["forbids_0", "no_action"]
    assert areas.region_property.tolist() == [0, 1] and areas.n_outputs == N_OUT
    areas.save(tmp_path / "areas.npz")
    with np.load(tmp_path / "areas.npz") as data:  # no pickle
        assert data.files == REPORT_KEYS
        for key, value in areas.arrays().items():
            assert data[key].dtype == value.dtype
            np.testing.assert_array_equal(data[key], value)
    loaded = UnsafeAreas.load(tmp_path / "areas.npz")
    for key, value in areas.arrays().items():
        np.testing.assert_array_equal(loaded.arrays()[key], value)


def test_raw_corners_are_optional(two_properties) -> None:
    """A shield needs no raw-unit corners (two more arrays the size of the sub-areas)."""
    full = UnsafeAreas.from_report(two_properties)
    bare = UnsafeAreas.from_report(two_properties, raw=False)
    assert bare.raw_lo is None and bare.raw_hi is None
    assert list(bare.arrays()) == [k for k in REPORT_KEYS if k not in ("raw_lo", "raw_hi")]
    for key, value in bare.arrays().items():
        np.testing.assert_array_equal(value, full.arrays()[key])


def test_a_shield_from_areas_is_the_report_s_and_keeps_their_arrays(two_properties) -> None:
    import dataclasses

    shielded = dataclasses.replace(two_properties, properties=two_properties.properties[:1])
    areas = UnsafeAreas.from_report(shielded, raw=False)
    shield = Shield.from_areas(areas)
    assert np.shares_memory(shield.unsafe_lo, areas.lo)  # every property has an action
    same = Shield.from_report(shielded)
    for key, value in same.areas().arrays().items():
        np.testing.assert_array_equal(shield.areas().arrays()[key], value)


def test_a_shield_saves_its_own_columns(two_properties, tmp_path) -> None:
    shield = Shield.from_report(two_properties)
    assert list(shield.areas().arrays()) == SHIELD_KEYS
    assert list(Shield.from_report(two_properties, widen_ulps=2).areas().arrays()) == [
        *SHIELD_KEYS,
        "widen_ulps",
    ]


def test_the_required_columns_alone_load_with_defaults() -> None:
    areas = UnsafeAreas.from_arrays(
        {
            "lo": np.zeros((2, 3)),
            "hi": np.ones((2, 3)),
            "property": [0, 0],
            "actions": [4],
            "region_lo": np.zeros((1, 3)),
            "region_hi": np.ones((1, 3)),
            "region_property": [0],
            "unknown_key": np.zeros(7),
        }
    )
    assert areas.proven.tolist() == [False, False]
    assert areas.property_names.tolist() == ["property_0"]
    assert areas.n_outputs is None and areas.raw_lo is None
    assert "unknown_key" not in areas.arrays()
    empty = UnsafeAreas.from_arrays(
        {
            "lo": np.zeros(0),
            "hi": np.zeros(0),
            "property": [],
            "actions": [1],
            "region_lo": np.zeros((1, 3)),
            "region_hi": np.ones((1, 3)),
            "region_property": [0],
        }
    )
    assert empty.lo.shape == (0, 3) and empty.proven.shape == (0,)


def test_inconsistent_columns_are_refused(two_properties, tmp_path) -> None:
    good = UnsafeAreas.from_report(two_properties).arrays()
    with pytest.raises(ValueError, match=r"lo must be \(K, n\) = \(3, 9\)"):
        UnsafeAreas.from_arrays({**good, "lo": np.zeros((3, 8))})
    with pytest.raises(ValueError, match="proven must be"):
        UnsafeAreas.from_arrays({**good, "proven": [True]})
    with pytest.raises(ValueError, match="property_names must be"):
        UnsafeAreas.from_arrays({**good, "property_names": ["a"]})
    with pytest.raises(ValueError, match=r"region_property indices must lie in range\(2\)"):
        UnsafeAreas.from_arrays({**good, "region_property": [0, 2]})
    with pytest.raises(ValueError, match="n_outputs must be a single number"):
        UnsafeAreas.from_arrays({**good, "n_outputs": [1, 2]})
    with pytest.raises(KeyError):
        UnsafeAreas.from_arrays({k: v for k, v in good.items() if k != "actions"})
    np.savez(tmp_path / "short.npz", **{**good, "hi": good["hi"][:1]})
    with pytest.raises(IvspecError) as err:
        UnsafeAreas.load(tmp_path / "short.npz")
    assert err.value.diagnostics[0].code == "E802"
    assert "hi must be" in err.value.diagnostics[0].message


def test_values_that_do_not_fit_a_column_are_refused(two_properties, tmp_path) -> None:
    good = UnsafeAreas.from_report(two_properties).arrays()
    with pytest.raises(ValueError, match="property must hold whole numbers"):
        UnsafeAreas.from_arrays({**good, "property": good["property"] + 0.7})
    with pytest.raises(ValueError, match="lo must hold finite numbers"):
        UnsafeAreas.from_arrays({**good, "lo": np.full_like(good["lo"], np.nan)})
    with pytest.raises(ValueError, match="every box needs lo <= hi"):
        UnsafeAreas.from_arrays({**good, "lo": good["hi"] + 1.0})
    np.savez(tmp_path / "objects.npz", **good, extra=np.array([{}], dtype=object))
    with pytest.raises(IvspecError) as err:  # allow_pickle=False refuses it when read
        UnsafeAreas.load(tmp_path / "objects.npz")
    assert err.value.diagnostics[0].code == "E801"
