"""Review 8: the person hold (d6a796f, b38865d) and the UR5's self-only capsule pair (merge c30cd4f).

Defects the review found in how ``self_capsules`` records load, now refused at the boundary:

* a robot spec with more ``self_capsules`` records than the compiled step holds
  (``layout.SELF_CAPSULES_MAX`` = 8) passed the loader and then failed in ``Controller.__init__`` with a
  bare ``ValueError`` (backend "auto"), and on the command line with a traceback and exit 1;
* a record's numbers could be infinite (TOML ``inf``): ``distal_radius = inf`` or ``hold = inf`` loaded,
  and the safe preset then drove the arm about 1 m off a hold task in 1 s with nothing near.

Oracle: the loader's and the CLI's contract (one-line ``error: <field>: ...``, exit 2, via ``InputError``).
"""

from __future__ import annotations

import re
from importlib import resources

import pytest

from cobot_avoidance import Robot
from cobot_avoidance.cli import main
from cobot_avoidance.errors import InputError
from cobot_avoidance.layout import SELF_CAPSULES_MAX
from cobot_avoidance.robots import spec_from_text

UR5_TEXT = resources.files("cobot_avoidance.robots").joinpath("ur5.toml").read_text()
RECORD = re.search(r"^  (\{ distal = .*\}),$", UR5_TEXT, re.M).group(1)


def _spec_text(*records: str) -> str:
    """The UR5's spec with its ``self_capsules`` array replaced by ``records``."""
    head = UR5_TEXT.split("self_capsules = [")[0]
    return head + "self_capsules = [\n" + ",\n".join(records) + "\n]\n"


def _spec_file(tmp_path, *records: str):
    path = tmp_path / "ur5_mine.toml"
    path.write_text(_spec_text(*records))
    return path


def test_the_ur5_record_the_variants_start_from_loads():
    spec = spec_from_text(_spec_text(RECORD), "mine.toml")
    assert len(spec.self_capsules) == 1 and spec.self_capsules[0].hold == 0.01
    spec = spec_from_text(_spec_text(*[RECORD] * SELF_CAPSULES_MAX), "mine.toml")
    assert len(spec.self_capsules) == SELF_CAPSULES_MAX


def test_more_capsule_pairs_than_the_kernel_holds_is_an_input_error(tmp_path):
    with pytest.raises(InputError) as err:
        Robot.load(_spec_file(tmp_path, *[RECORD] * (SELF_CAPSULES_MAX + 1)))
    assert err.value.field == "robot" and "\n" not in str(err.value)
    assert f"has {SELF_CAPSULES_MAX + 1} records" in str(err.value) and f"at most {SELF_CAPSULES_MAX}" in str(err.value)


def test_the_cli_refuses_too_many_capsule_pairs_in_one_line(tmp_path, capsys):
    spec = _spec_file(tmp_path, *[RECORD] * (SELF_CAPSULES_MAX + 1))
    scenario = tmp_path / "short.toml"
    scenario.write_text(f'name = "short"\nrobot = "{spec}"\nduration = 0.01\ndt = 0.001\n'
                        '[task]\nkind = "hold"\n[params]\npreset = "safe"\n')
    code = main(["run", str(scenario)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("error: robot: ") and err.count("\n") == 1 and "self_capsules" in err


@pytest.mark.parametrize("old, new", [
    ("distal_radius = 0.0592", "distal_radius = inf"),
    ("hold = 0.01", "hold = inf"),
    ("proximal_along = [0.06, 0.30]", "proximal_along = [0.06, inf]"),
    ("proximal_along = [0.06, 0.30]", "proximal_along = [nan, 0.30]"),
    ("hold = 0.01", "hold = nan"),
])
def test_an_infinite_number_in_a_record_is_an_input_error(old, new):
    assert old in RECORD
    with pytest.raises(InputError) as err:
        spec_from_text(_spec_text(RECORD.replace(old, new)), "mine.toml")
    assert err.value.field == "robot" and "\n" not in str(err.value)


@pytest.mark.parametrize("old, new", [
    ("q0 = [0.0, ", "q0 = [inf, "),
    ("offset = [0.0, 0.0, 0.425]", "offset = [0.0, nan, 0.425]"),
])
def test_a_non_finite_start_or_point_offset_is_an_input_error(old, new):
    """The same check on the spec's other arrays of numbers (q0 in [rad], a point's offset in [m])."""
    assert old in UR5_TEXT
    with pytest.raises(InputError) as err:
        spec_from_text(UR5_TEXT.replace(old, new, 1), "mine.toml")
    assert err.value.field == "robot" and "finite" in str(err.value) and "\n" not in str(err.value)
