import pytest

from loadcam.config import Config, ConfigError, describe, from_dict, load_config, replace_section


def test_defaults_are_valid():
    c = Config()
    assert c.vehicle.id == "sim1"
    assert c.detect.hsv_hi == [179, 255, 60]


@pytest.mark.parametrize(
    "data, needle",
    [
        ({"camera": {"modle": "pinhole"}}, "camera.modle"),
        ({"nosuch": {}}, "nosuch"),
        ({"detect": {"hsv_lo": [0, 300, 0]}}, "hsv_lo must be three ints"),
        ({"detect": {"min_area_px": 0}}, "detect.min_area_px must be in 1"),
        ({"camera": {"model": "fisheye"}}, "camera.model must be one of pinhole, fov_linear"),
        ({"control": {"rcmap": "AETT"}}, "rcmap"),
        ({"vehicle": {"id": "Sim 1"}}, "vehicle.id"),
        ({"load": {"cable_length_m": "long"}}, "load.cable_length_m must be a finite number"),
        ({"camera": {"image_size": [640]}}, "camera.image_size must have 2 elements"),
        ({"mount": {"servo": {"roll_limit_deg": 200}}}, "mount.servo.roll_limit_deg"),
    ],
)
def test_bad_values_name_the_key(data, needle):
    with pytest.raises(ConfigError, match=needle.replace("[", r"\[").replace(".", r"\.")):
        from_dict(Config, data)


AUTO_KEYS = [
    ("control", "swing_rate_gain_s"),
    ("control", "swing_max_offset_m"),
    ("control", "load_timeout_s"),
    ("control", "load_stream_timeout_s"),
    ("sim", "cable_length_m"),
    ("estimate", "physics_error_rate_rad_s"),
]


@pytest.mark.parametrize("section, name", AUTO_KEYS)
def test_auto_is_null_and_the_old_zero_is_refused(tmp_path, section, name):
    assert getattr(getattr(Config(), section), name) is None
    p = tmp_path / "v.yaml"
    p.write_text(f"{section}:\n  {name}: null\n")
    assert getattr(getattr(load_config(p), section), name) is None
    p.write_text(f"{section}:\n  {name}: 0\n")
    with pytest.raises(ConfigError) as info:
        load_config(p)
    message = str(info.value)
    assert f"{section}.{name}: 0 no longer means auto; write null for auto" in message
    assert "\n" not in message
    assert getattr(getattr(from_dict(Config, {section: {name: 0.5}}), section), name) == 0.5


def test_auto_keys_are_the_declared_ones():
    declared = [
        (section, name)
        for section, value in vars(Config()).items()
        for name, f in getattr(type(value), "__dataclass_fields__", {}).items()
        if f.metadata.get("auto")
    ]
    assert sorted(declared) == sorted(AUTO_KEYS)


def test_load_file_and_errors(tmp_path):
    p = tmp_path / "v.yaml"
    p.write_text("vehicle: {id: drone7}\nload: {cable_length_m: 2}\n")
    c = load_config(p)
    assert c.vehicle.id == "drone7" and c.load.cable_length_m == 2.0
    p.write_text("- a list\n")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_config(p)
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config(tmp_path / "missing.yaml")


def test_replace_section_validates_and_merges():
    c = Config()
    c2 = replace_section(c, "detect", {"min_area_px": 99})
    assert c2.detect.min_area_px == 99 and c2.detect.hsv_hi == c.detect.hsv_hi
    with pytest.raises(ConfigError):
        replace_section(c, "detect", {"hsv_hi": [500, 0, 0]})


def test_describe_lists_every_leaf_key():
    names = [n for n, _, _ in describe()]
    assert "camera.camera_matrix" in names and "mount.servo.time_constant_s" in names


def test_reference_yaml_is_current_and_loads():
    """config/reference.yaml documents every key; it must match the declarations and load."""
    from loadcam.tools.config_reference import REFERENCE, reference_text

    assert REFERENCE.read_text(encoding="utf-8") == reference_text(), (
        "config/reference.yaml is stale: run python -m loadcam.tools.config_reference"
    )
    assert load_config(REFERENCE) == Config()


def test_example_configs_load():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    for name in ("example.yaml", "ground.yaml", "reference.yaml"):
        load_config(root / "config" / name)
