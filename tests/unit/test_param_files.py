"""Parameter files: both formats written and read back exactly; every bad line is one clear
error naming the file and line."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from groundtune.errors import DataError
from groundtune.link.param_files import (
    format_for_path,
    format_param_file,
    parse_param_file,
    read_param_file,
    write_param_file,
)

NAMES = st.from_regex(r"[A-Z][A-Z0-9_]{0,15}", fullmatch=True)
VALUES = st.floats(allow_nan=False, allow_infinity=False, width=64)


@given(st.dictionaries(NAMES, VALUES, min_size=1, max_size=8), st.sampled_from(["qgc", "mp"]))
def test_every_finite_value_reads_back_exactly_in_both_formats(values: dict[str, float],
                                                              fmt: str) -> None:
    parsed = parse_param_file(format_param_file(values, fmt, comment="a\nb"))  # type: ignore[arg-type]
    assert parsed.values == values and list(parsed.values) == list(values)
    assert parsed.format == fmt


def test_qgc_lines_carry_ids_and_types_and_mp_lines_are_name_comma_value(tmp_path: Path) -> None:
    qgc = write_param_file(tmp_path / "g.params", {"SAS_KQ": 0.068, "RC2_TRIM": 1500.0},
                           types={"RC2_TRIM": 4}, system_id=7, component_id=1)
    assert qgc.read_text().splitlines()[-2:] == ["7\t1\tSAS_KQ\t0.068\t9",
                                                  "7\t1\tRC2_TRIM\t1500\t4"]
    assert read_param_file(qgc).types == {"SAS_KQ": 9, "RC2_TRIM": 4}
    mp = write_param_file(tmp_path / "g.param", {"SAS_KQ": 0.068})
    assert mp.read_text().splitlines() == ["SAS_KQ,0.068"]
    # Mission Planner files in the wild: spaces around the comma, CRLF, trailing comments
    assert parse_param_file("# saved\r\nSAS_KQ , 0.05\r\n\r\n").values == {"SAS_KQ": 0.05}


@pytest.mark.parametrize(("text", "words"), [
    ("SAS_KQ,fast\n", ["line 1", "SAS_KQ", "'fast'", "not a number"]),
    ("SAS_KQ,nan\n", ["line 1", "not a finite number"]),
    ("# c\nSAS_KQ,0.1\nSAS_KQ,0.2\n", ["line 3", "twice"]),
    ("THIS_NAME_IS_TOO_LONG,1\n", ["line 1", "not a parameter name"]),
    ("1\t1\tSAS_KQ\t0.1\n", ["line 1", "5 tab-separated fields"]),
    ("1\t1\tSAS_KQ\t0.1\t9\nSAS_KALPHA,0\n", ["line 2", "mixes"]),
    ("SAS_KQ 0.1\n", ["line 1", "NAME,VALUE"]),
    ("# only a comment\n", ["no parameter lines"]),
])
def test_bad_files_are_one_error_naming_file_and_line(tmp_path: Path, text: str,
                                                      words: list[str]) -> None:
    path = tmp_path / "bad.param"
    path.write_text(text)
    with pytest.raises(DataError) as err:
        read_param_file(path)
    assert "bad.param" in str(err.value) and all(w in str(err.value) for w in words), err.value


def test_missing_file_and_unknown_suffix(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="does not exist"):
        read_param_file(tmp_path / "none.params")
    assert format_for_path("x.params") == "qgc" and format_for_path("x.PARAM") == "mp"
    with pytest.raises(DataError, match=r"'\.json'.*\.params.*\.param"):
        format_for_path("x.json")
