"""A gains file sets the gains it names over its base preset; every mistake names the file, the
line or field, and the fix."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.cli import assert_one_error_line, run_app
from twin.control.gains import GAIN_PRESETS
from twin.control.gains_file import MAX_GAINS_BYTES, gains_from_text, gains_option, load_gains_file
from twin.model.errors import ScenarioError


def test_a_file_sets_its_gains_over_its_base_preset() -> None:
    """k_s1 from the file, the rest from the exp preset it names."""
    g = gains_from_text(json.dumps({"base": "exp", "gains": {"k_s1": 0.5}}), "g.json").gains
    assert g.k_s1 == 0.5 and g.k_p1 == GAIN_PRESETS["exp"].k_p1


def test_a_byte_order_mark_is_not_an_error() -> None:
    """A gains file saved with a UTF-8 byte-order mark reads like the same file without it."""
    text = '{"gains": {"k_s1": 0.5}}'
    assert gains_from_text("\ufeff" + text, "g.json").gains == gains_from_text(text, "g.json").gains


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('{"gains": {"k_s1": 0.5,}}', "g.json, line 1, column 24: not valid JSON"),
        ('{"k_s1": 0.5}', 'a gains file is a JSON object with "gains"'),
        ('{\n"gains": {\n"k_s9": 0.5}}', "g.json, line 3, field gains.k_s9: unknown gain"),
        ('{"gains": {"lam": "x"}}', "field gains.lam: 'x' is not a finite number"),
        ('{"gains": {"lam": -1}}', "field gains.lam: -1 is not in [0, 2]"),
        ('{"base": "fast", "gains": {}}', "base 'fast' is not a preset"),
        ('{"base": ["sim"], "gains": {}}', "base ['sim'] is not a preset"),
        ('{"method": "nonsense", "gains": {}}', "method 'nonsense' is not a method; use one of"),
        ('{"method": 3, "gains": {}}', "method 3 is not a method"),
        ('{"kind": "afp-twin study", "gains": {}}', "kind 'afp-twin study' is not a gains file's"),
        ('{"gains": ' + "[" * 100_000 + "]" * 100_000 + "}", "nested too deeply"),
    ],
)
def test_bad_gains_files_are_refused_with_where_and_fix(text: str, message: str) -> None:
    """Each mistake: one ScenarioError on the gains field with the place and the fix."""
    with pytest.raises(ScenarioError) as e:
        gains_from_text(text, "g.json")
    assert e.value.field == "gains" and message in str(e.value), str(e.value)


def test_the_gains_option_takes_a_preset_or_a_file(tmp_path: Path) -> None:
    """--gains exp is the preset; --gains PATH.json the file's; anything else is refused."""
    assert gains_option("exp") == GAIN_PRESETS["exp"]
    p = tmp_path / "gains.json"
    p.write_text(json.dumps({"gains": {"k_s2": 0.2}}))
    assert gains_option(str(p)).k_s2 == 0.2
    with pytest.raises(ScenarioError, match="a preset"):
        gains_option("fast")


def test_the_headless_mode_reports_the_file_gains_it_ran(tmp_path: Path) -> None:
    """A headless run with --gains FILE records the file's values; a missing file is one error."""
    p = tmp_path / "gains.json"
    p.write_text(json.dumps({"gains": {"k_s1": 0.45, "lam": 0.2}}))
    r = run_app(
        "run",
        "--out",
        str(tmp_path / "o"),
        "--methods",
        "pblf",
        "--duration",
        "1",
        "--gains",
        str(p),
    )
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["scenario"]["gains"]["values"]["k_s1"] == 0.45
    assert summary["scenario"]["gains"]["preset"] is None
    r = run_app("run", "--out", str(tmp_path / "o"), "--gains", str(tmp_path / "no.json"))
    assert_one_error_line(r, "--gains: ")
    assert "cannot read the gains file" in r.stderr


@pytest.mark.parametrize("target", ["/dev/zero", "fifo"])
def test_a_gains_path_to_a_device_or_fifo_is_refused_unread(tmp_path: Path, target: str) -> None:
    """gains.json linking to /dev/zero (read until a MemoryError) or a FIFO (it hung) is one
    ScenarioError of the field gains, at once."""
    import os
    import time

    p = tmp_path / "gains.json"
    if target == "fifo":
        os.mkfifo(p)
    else:
        p.symlink_to(target)
    t0 = time.perf_counter()
    with pytest.raises(ScenarioError) as e:
        gains_option(str(p))
    kind = "a FIFO" if target == "fifo" else "a device"
    assert e.value.field == "gains"
    assert str(e.value) == f"{p} is {kind}, not a regular file; give a file (a gains file)"
    assert time.perf_counter() - t0 < 1.0


def test_a_gains_file_over_its_cap_is_refused_while_read(tmp_path: Path) -> None:
    """A gains file of more than 1 MiB is refused by its bytes read, not by its stated size."""
    p = tmp_path / "big.json"
    p.write_text('{"gains": {}, "pad": "' + "x" * MAX_GAINS_BYTES + '"}')
    with pytest.raises(ScenarioError, match=r"big.json holds more than 1 MiB"):
        load_gains_file(p)


def test_a_gain_name_of_thousands_of_characters_is_cut_in_the_message() -> None:
    """An unknown gain named by 5,000 characters (found by the fuzz tests: the message quoted it
    whole) is refused with its name cut to a few dozen characters."""
    with pytest.raises(ScenarioError) as e:
        gains_from_text('{"gains": {"k_p' + "9" * 5000 + '": 1}}', "g.json")
    assert len(str(e.value)) < 200
    assert str(e.value).startswith(
        "g.json, line 1, field gains.k_p999"
    ) and "...: unknown gain" in str(e.value)
