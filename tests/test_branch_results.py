"""Branch datasets (NetCDF round trip with the scipy engine), rattle bands, branch plots."""

import numpy as np
import pytest
import xarray as xr

from hbtool.results.branch import IMPACT_CODES, bands, branch_dataset


def small_branch():
    rpm = np.array([1000.0, 1500.0, 2000.0, 2500.0, 3000.0])
    return branch_dataset(
        "rpm",
        rpm,
        "r/min",
        "engine speed",
        np.arange(5.0),
        {
            "stable": (("point",), np.array([True, True, False, True, True]), {"units": "1", "long_name": "stable"}),
            "pp_disp": (
                ("point", "mesh"),
                np.arange(10.0).reshape(5, 2) * 1e-5,
                {"units": "m", "long_name": "peak-to-peak mesh deflection"},
            ),
        },
        special_points=[{"kind": "fold", "value": 1750.0, "lo": 1749.0, "hi": 1751.0, "index": 1}],
        coords={"mesh": ("mesh", ["engaged", "unloaded"], {"long_name": "gear pair", "units": "1"})},
        attrs={"status": 0, "message": "ok", "success": True, "options": {"ds": 0.1}},
    )


def test_netcdf_round_trip_with_scipy(tmp_path):
    ds = small_branch()
    path = tmp_path / "b.nc"
    ds.to_netcdf(path, engine="scipy")
    back = xr.load_dataset(path, engine="scipy")
    np.testing.assert_array_equal(back["stable"].values, [1, 1, 0, 1, 1])
    assert back["stable"].dtype == np.int8
    np.testing.assert_allclose(back["pp_disp"].values, ds["pp_disp"].values)
    assert back["rpm"].attrs["units"] == "r/min"
    assert list(back["special_kind"].values) == ["fold"]
    assert back.attrs["success"] == 1 and '"ds": 0.1' in back.attrs["options"]


def test_complex_and_unlabelled_variables_are_refused():
    with pytest.raises(TypeError, match="complex"):
        branch_dataset(
            "x", [1.0], "1", "x", [0.0], {"a": (("point",), np.array([1j]), {"units": "1", "long_name": "a"})}
        )
    with pytest.raises(ValueError, match="lacks attributes"):
        branch_dataset("x", [1.0], "1", "x", [0.0], {"a": (("point",), np.array([1.0]), {"units": "1"})})


def test_rattle_bands():
    rpm = [1000, 1100, 1200, 1300, 1400, 1500, 1600]
    codes = [0, 1, 1, 2, 2, 0, 1]
    assert bands(rpm, codes) == [
        {"from": 1100.0, "to": 1200.0, "impact": "single-sided"},
        {"from": 1300.0, "to": 1400.0, "impact": "double-sided"},
        {"from": 1600.0, "to": 1600.0, "impact": "single-sided"},
    ]
    # an invalid point splits a band
    assert bands(rpm, codes, valid=[1, 1, 0, 1, 1, 1, 1])[0] == {"from": 1100.0, "to": 1100.0, "impact": "single-sided"}
    assert IMPACT_CODES["double-sided"] == 2


def test_branch_plot_splits_stable_and_unstable_runs():
    from hbtool.plots.branch import branch_plot

    x = np.linspace(0, 1, 9)
    stable = np.array([1, 1, 1, 0, 0, 0, 1, 1, 1], bool)
    ax = branch_plot(x, x**2, stable, specials=[("fold", 0.3, 0.09)], label="branch")
    styles = [ln.get_linestyle() for ln in ax.lines if len(ln.get_xdata()) > 1]
    assert styles == ["-", "--", "-"]
    # runs share their boundary point: the dashed run starts at the last stable point
    dashed = [ln for ln in ax.lines if ln.get_linestyle() == "--"][0]
    assert dashed.get_xdata()[0] == pytest.approx(x[2])
    assert [t.get_text() for t in ax.legend().get_texts()] == ["branch", "branch (unstable)", "fold"]
