"""Configuration files, --set overrides, and validation of bad input."""

import tomllib

import numpy as np
import pytest

from hbtool.config import apply_override, default_config, dumps_toml, load_config, load_vehicle, vehicle_from_config
from hbtool.exceptions import ConfigError, ModelError


def test_default_vehicle_has_the_papers_clutches_and_conditions(vehicle):
    assert set(vehicle.clutches) == {"A", "B", "C"}
    assert set(vehicle.conditions) == {"wot", "coast"}
    assert vehicle.clutches["C"].positive_angles == (0.11, 0.26, 0.26, 0.64)


def test_toml_round_trip_of_the_default(tmp_path):
    cfg = default_config()
    text = dumps_toml(cfg)
    assert tomllib.loads(text) == cfg
    path = tmp_path / "copy.toml"
    path.write_text(text)
    again = load_vehicle(path)
    ref = load_vehicle()
    assert again.driveline == ref.driveline
    assert dict(again.clutches) == dict(ref.clutches)
    assert again.conditions["coast"] == ref.conditions["coast"]


def test_partial_user_file_is_merged_over_the_default(tmp_path):
    path = tmp_path / "partial.toml"
    path.write_text(
        "[driveline.inertia]\nflywheel = 0.25\n\n[clutch.D]\nstiffness = [100.0]\n"
        "hysteresis = [1.0]\npositive_angles = [0.3]\nnegative_angles = [-0.3]\n"
    )
    v = load_vehicle(path)
    assert v.driveline.inertia.flywheel == 0.25
    assert v.driveline.inertia.clutch_hub == 5.76e-3
    assert set(v.clutches) == {"A", "B", "C", "D"}


def test_set_override_flywheel_as_written_in_the_issue():
    v = load_vehicle(overrides=["driveline.inertia.flywheel=0.2"])
    assert v.driveline.inertia.flywheel == 0.2


def test_set_override_list_entry_and_string():
    cfg = apply_override(default_config(), "clutch.A.stiffness[3]=2000")
    cfg = apply_override(cfg, "driveline.mesh.law=tanh")
    v = vehicle_from_config(cfg)
    assert v.clutches["A"].stiffness[3] == 2000.0
    assert v.driveline.mesh.law == "tanh"


@pytest.mark.parametrize(
    "override, field",
    [
        ("driveline.inertia.flywheel=-0.1", "driveline.inertia.flywheel must be > 0, got -0.1"),
        ("driveline.inertia.vehicle=0", "driveline.inertia.vehicle must be > 0, got 0"),
        ("driveline.inertia.flywheel=abc", "driveline.inertia.flywheel must be a number, got 'abc'"),
        ("clutch.A.positive_angles=[0.05, 0.3, 0.16, 0.39]", "clutch.A.positive_angles must be non-decreasing"),
        ("clutch.A.negative_angles=[-0.04, -0.09, -0.05, -0.15]", "clutch.A.negative_angles must be non-increasing"),
        ("clutch.A.hysteresis=[0.98, 1.96, 19.6]", "clutch.A.hysteresis has 3 entries but clutch.A.stiffness has 4"),
        ("clutch.B.stiffness[1]=-5", r"clutch.B.stiffness\[1\] must be >= 0, got -5"),
        ("driveline.foo=1", "unknown config key 'driveline.foo'"),
        ("clutch.A.spring=1", "unknown config key 'clutch.A.spring'"),
        ("condition.wot.rpm=0", "condition.wot.rpm must be > 0, got 0"),
        ("driveline.mesh.law=cubic", "driveline.mesh.law must be one of"),
        ("condition.coast.drag=both", "condition.coast.drag must be one of"),
        ("drag.final_drive_ratio=3.0", r"drag.final_drive_ratio = 3.0\) exceeds the mean engine torque"),
    ],
)
def test_bad_values_name_the_field_and_value(override, field):
    with pytest.raises(ModelError, match=field):
        load_vehicle(overrides=[override])


def test_unknown_key_in_a_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[driveline.inertia]\nflywheal = 0.2\n")
    with pytest.raises(ConfigError, match="unknown config key 'driveline.inertia.flywheal'"):
        load_vehicle(path)


def test_malformed_toml_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[driveline\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(path)


def test_override_without_equals_sign():
    with pytest.raises(ConfigError, match="key=value"):
        load_vehicle(overrides=["driveline.inertia.flywheel"])


def test_engine_speed_must_be_positive(vehicle):
    for rpm in (0.0, -100.0, float("nan")):
        with pytest.raises(ModelError, match="rpm must be > 0|rpm must be finite"):
            vehicle.case("A", "wot", rpm)


def test_unknown_clutch_and_condition(vehicle):
    with pytest.raises(ModelError, match="unknown clutch 'Z'"):
        vehicle.case("Z", "wot")
    with pytest.raises(ModelError, match="unknown condition 'idle'"):
        vehicle.case("A", "idle")


def test_stoppers_follow_the_condition(vehicle):
    assert vehicle.case("A", "coast").clutch.stopper_negative
    assert vehicle.case("B", "coast").clutch.stopper_negative
    assert not vehicle.case("C", "coast").clutch.stopper_negative
    assert not vehicle.case("A", "wot").clutch.stopper_negative


def test_firing_frequency(vehicle):
    assert vehicle.case("A", "wot", 1800).operating.firing_frequency == pytest.approx(60.0)
    assert vehicle.case("A", "coast").operating.firing_frequency == pytest.approx(100.0)
    assert np.isclose(vehicle.case("A", "wot", 1800).operating.firing_omega, 2 * np.pi * 60)


def test_vehicle_builder_builds_what_load_vehicle_builds_and_names_a_bad_key():
    """The parse-once builder of a parameter continuation: the same vehicle as load_vehicle with
    the override, over the file and the other overrides; a bad value names the key."""
    from hbtool.config import vehicle_builder

    at = vehicle_builder("clutch.C.stiffness[3]", overrides=["driveline.inertia.flywheel=0.2"])
    for value in (450.0, 900.0):
        ref = load_vehicle(overrides=["driveline.inertia.flywheel=0.2", f"clutch.C.stiffness[3]={value!r}"])
        assert at(value).config == ref.config
        assert at(value).clutches["C"].stiffness[3] == value and at(value).driveline.inertia.flywheel == 0.2
    with pytest.raises(ModelError, match="stiffness"):
        at(-1.0)
    with pytest.raises(ConfigError, match="nonsense"):
        vehicle_builder("clutch.C.nonsense")(1.0)
