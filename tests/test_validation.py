"""Input validation at the boundary: every malformed scenario or parameter is one ``error:`` line.

Each file of ``tests/data/bad/`` starts with ``# field: <name>``, the field its error must name.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from cobot_avoidance.cli import main
from cobot_avoidance.errors import InputError
from cobot_avoidance.params import PRESETS, Params
from cobot_avoidance.scenarios import load_scenario, scenario_from_dict

BAD = Path(__file__).parent / "data" / "bad"
BAD_FILES = sorted(BAD.glob("*.toml"))


def expected_field(path: Path) -> str:
    first = path.read_bytes().split(b"\n", 1)[0].decode("ascii")
    assert first.startswith("# field: "), f"{path.name} lacks its '# field:' header"
    return first[len("# field: "):].strip()


def test_corpus_has_at_least_30_malformed_files():
    assert len(BAD_FILES) >= 30


@pytest.mark.parametrize("path", BAD_FILES, ids=[p.stem for p in BAD_FILES])
def test_cli_rejects_malformed_scenario_with_one_line_naming_the_field(path, capfd):
    code = main(["run", str(path)])
    out, err = capfd.readouterr()
    assert code == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    field = expected_field(path)
    assert lines[0].startswith(f"error: {field}: "), lines[0]
    assert "Traceback" not in err
    # `<what is wrong> (<what is allowed>)`
    assert lines[0].endswith(")") and " (" in lines[0], lines[0]


def test_the_corpus_base_document_is_valid(tmp_path):
    """The malformed files are one mistake away from a valid scenario."""
    text = (BAD / "dt_zero.toml").read_text().replace("dt = 0\n", "dt = 0.001\n")
    path = tmp_path / "ok.toml"
    path.write_text(text)
    sc = load_scenario(path)
    assert sc.steps == 10 and len(sc.obstacles) == 1 and sc.mode == "I"


def test_cli_rejects_unknown_mode_option(capfd):
    assert main(["run", "fixed-pose", "--mode", "IV"]) == 2
    err = capfd.readouterr().err
    assert err.startswith("error: mode: unknown mode 'IV'") and len(err.splitlines()) == 1


def test_cli_rejects_unknown_scenario_name_with_suggestion(capfd):
    assert main(["run", "fixed-pos"]) == 2
    err = capfd.readouterr().err
    assert err.startswith("error: scenario: ") and "did you mean 'fixed-pose'" in err


def test_cli_usage_mistake_is_one_line(capfd):
    assert main(["walk"]) == 2
    err = capfd.readouterr().err
    assert err.startswith("error: arguments: ") and len(err.splitlines()) == 1


def test_q0_length_is_the_robots_nv():
    base = load_scenario("fixed-pose")
    data = {"name": "x", "robot": "ur5", "duration": 0.01, "dt": 0.001, "q0": list(base.q0[:5])}
    with pytest.raises(InputError) as exc:
        scenario_from_dict(data)
    assert exc.value.field == "q0" and "must have 6 entries" in str(exc.value)


def test_scenario_mode_key_is_read():
    base = load_scenario("fixed-pose")
    data = {"name": "x", "robot": "ur5", "duration": 0.01, "dt": 0.001, "q0": list(base.q0), "mode": "iii"}
    assert scenario_from_dict(data).mode == "III"


def test_params_preset_safe_in_toml_sets_capsule_radii_and_priority_law():
    base = load_scenario("fixed-pose")
    data = {"name": "x", "robot": "ur5", "duration": 0.01, "dt": 0.002, "q0": list(base.q0),
            "params": {"preset": "safe", "v_rep": 2.0}}
    p = scenario_from_dict(data).params
    assert (p.link_radius, p.law, p.v_rep, p.dt) == ("capsule", "priority", 2.0, 0.002)


# --- Params() built directly -------------------------------------------------------------------

def test_default_params_are_table_2_and_parameters_md():
    p = Params()
    assert (p.r_inf, p.r_sup, p.v_inf, p.v_sup, p.dt, p.k_e, p.qd_max) == (0.09, 0.15, 0.1, 0.5, 1e-3, 20.0, math.pi)
    assert (p.r_min, p.v_rep, p.eps, p.lambda_max) == (0.05, 4.0, 0.05, 0.05)
    assert (p.link_radius, p.law, p.sensor_timeout) == ("axis", "paper", 0.05)


def test_paper_preset_is_the_default():
    assert Params.preset("paper") == Params()
    assert set(PRESETS) == {"paper", "safe"}


def test_safe_preset_keeps_the_paper_numbers_and_changes_what_they_are_measured_from():
    s = Params.preset("safe")
    assert (s.r_inf, s.r_sup, s.r_min, s.v_rep, s.k_e) == (0.09, 0.15, 0.05, 4.0, 20.0)
    assert s.link_radius == "capsule" and s.law == "priority" and s.saturation == "scale"
    assert Params.preset("safe", r_sup=0.2).r_sup == 0.2


def test_unknown_preset_suggests_the_nearest():
    with pytest.raises(InputError) as exc:
        Params.preset("saf")
    assert exc.value.field == "preset" and "did you mean 'safe'" in str(exc.value)


@pytest.mark.parametrize("field, value, words", [
    ("r_inf", 0.0, "out of range"),
    ("r_min", -0.01, "out of range"),
    ("r_min", 0.09, "below r_inf"),
    ("r_sup", 0.08, ">= r_inf"),
    ("v_inf", -1.0, "out of range"),
    ("v_sup", 0.1, "above v_inf"),
    ("v_rep", float("nan"), "finite"),
    ("k_e", float("inf"), "finite"),
    ("k_e", 1001.0, "overshoot"),
    ("eps", 0.0, "out of range"),
    ("lambda_max", -0.1, "out of range"),
    ("qd_max", 0.0, "out of range"),
    ("qd_max", 1e9, "out of range"),
    ("dt", 0.0, "out of range"),
    ("dt", 2.0, "out of range"),
    ("sensor_timeout", -0.05, "out of range"),
    ("dt", True, "must be a number"),
    ("v_rep", "4", "must be a number"),
    ("v_rep", None, "must be a number"),
    ("r_sup", [0.15], "must be a number"),
    ("k_e", 10**400, "too large"),
    ("saturation", "clamp", "unknown value"),
    ("saturation", None, "must be a string"),
    ("radius_speed", "relativ", "did you mean 'relative'"),
    ("link_radius", "mesh", "unknown value"),
    ("law", 3, "must be a string"),
])
def test_params_reject_bad_field(field, value, words):
    with pytest.raises(InputError) as exc:
        Params(**{field: value})
    assert exc.value.field == field
    assert words in str(exc.value)
    assert exc.value.allowed  # says what is allowed


def test_params_accept_integers_and_store_floats():
    p = Params(k_e=10, dt=1e-3, qd_max=3)
    assert isinstance(p.k_e, float) and p.k_e == 10.0 and isinstance(p.qd_max, float)


def test_from_mapping_names_unknown_key_with_prefix_and_suggestion():
    with pytest.raises(InputError) as exc:
        Params.from_mapping({"r_sub": 0.2})
    assert exc.value.field == "params.r_sub" and "did you mean 'r_sup'" in str(exc.value)


def test_from_mapping_explains_that_mode_is_not_a_parameter():
    with pytest.raises(InputError) as exc:
        Params.from_mapping({"mode": "II"})
    assert exc.value.field == "params.mode" and "top-level `mode`" in str(exc.value)
