"""FrameSpec parsing and output path placeholders (hdfx.output.frames / .paths)."""

from __future__ import annotations

import pytest
from pxr import UsdUtils

from hdfx.errors import FrameSpecError, HdfxError, OutputError
from hdfx.output.frames import frame_digits, parse_frame_spec
from hdfx.output.paths import OutputPattern, aov_path


# -- FrameSpec -------------------------------------------------------------------


def test_range_with_stride_and_single_frame():
    assert parse_frame_spec("101:109x2,120") == [101, 103, 105, 107, 109, 120]


def test_single_frame_and_plain_range():
    assert parse_frame_spec("7") == [7.0]
    assert parse_frame_spec("1:4") == [1, 2, 3, 4]
    assert parse_frame_spec("3:3") == [3.0]


def test_stride_not_reaching_end():
    assert parse_frame_spec("101:110x2") == [101, 103, 105, 107, 109]


def test_negative_frames():
    assert parse_frame_spec("-5:-1") == [-5, -4, -3, -2, -1]
    assert parse_frame_spec("-10:10x5") == [-10, -5, 0, 5, 10]
    assert parse_frame_spec("-3") == [-3.0]


def test_fractional_strides():
    assert parse_frame_spec("1:2x0.5") == [1, 1.5, 2]
    assert parse_frame_spec("1:2x0.25") == [1, 1.25, 1.5, 1.75, 2]


def test_fractional_end_inclusive_within_epsilon():
    # USD's floor((end - start + stride) / stride) drops 0.7 here through
    # float rounding; the end is inclusive for us.
    frames = parse_frame_spec("0:0.7x0.1")
    assert frames == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
    assert frames[3] == 0.3  # rounded, not 0.30000000000000004


def test_reversed_ranges_go_down_like_usd():
    assert parse_frame_spec("5:1") == [5, 4, 3, 2, 1]
    assert parse_frame_spec("5:1x-2") == [5, 3, 1]
    assert parse_frame_spec("10:9x-0.5") == [10, 9.5, 9]


def test_order_and_duplicates_kept():
    assert parse_frame_spec("3,1:3,2") == [3, 1, 2, 3, 2]


def test_blanks_allowed():
    assert parse_frame_spec(" 1 , 5:7 ") == [1, 5, 6, 7]


@pytest.mark.parametrize(
    "spec",
    ["101:109x2", "101:110x2", "101:104x0.5", "105:101", "5:1x-1", "-10:10x5", "1:2x0.3", "1e1:2e1x5"],
)
def test_matches_usd_timecoderange(spec):
    usd = [t.GetValue() for t in UsdUtils.TimeCodeRange.CreateFromFrameSpec(spec)]
    assert parse_frame_spec(spec) == pytest.approx(usd, abs=1e-9)


@pytest.mark.parametrize(
    "spec, quoted",
    [
        ("abc", "'abc'"),
        ("1:5x0", "'1:5x0'"),
        ("1:5x-1", "'1:5x-1'"),
        ("5:1x1", "'5:1x1'"),
        ("1,,3", "''"),
        ("1,", "''"),
        ("1:5x", "'1:5x'"),
        ("1x2", "'1x2'"),
        ("1:2:3", "'1:2:3'"),
        ("1:nan", "'1:nan'"),
        ("inf", "'inf'"),
        ("1_0", "'1_0'"),
        ("1:abc", "'1:abc'"),
    ],
)
def test_bad_specs_raise_quoting_the_item(spec, quoted):
    with pytest.raises(FrameSpecError) as info:
        parse_frame_spec(spec)
    message = str(info.value)
    assert quoted in message
    assert "\n" not in message
    assert isinstance(info.value, HdfxError)


def test_empty_spec_raises():
    with pytest.raises(FrameSpecError):
        parse_frame_spec("")
    with pytest.raises(FrameSpecError):
        parse_frame_spec("   ")


def test_huge_spec_rejected():
    with pytest.raises(FrameSpecError, match="limit"):
        parse_frame_spec("1:1e12")


def test_frame_digits():
    assert frame_digits([101, 103]) == (3, 0)
    assert frame_digits([1, 1.5, 2]) == (1, 1)
    assert frame_digits([101, 101.25]) == (3, 2)
    assert frame_digits([-1234, 5]) == (4, 0)
    assert frame_digits(parse_frame_spec("0:0.7x0.1")) == (1, 1)
    assert frame_digits([]) == (1, 0)


# -- output paths ------------------------------------------------------------------


def test_padding():
    pattern = OutputPattern("out/shot.####.exr")
    assert pattern.has_placeholder
    assert pattern.format(101) == "out/shot.0101.exr"
    assert pattern.format(7.0) == "out/shot.0007.exr"
    assert pattern.format(123456) == "out/shot.123456.exr"


def test_fractional_placeholder():
    pattern = OutputPattern("out/shot.###.##.exr")
    assert pattern.format(101.5) == "out/shot.101.50.exr"
    assert pattern.format(101) == "out/shot.101.00.exr"
    assert pattern.format(1.25) == "out/shot.001.25.exr"


def test_negative_frames_keep_digit_count():
    pattern = OutputPattern("shot.###.png")
    assert pattern.format(-5) == "shot.-005.png"
    assert pattern.format(0) == "shot.000.png"
    assert OutputPattern("s.##.#.exr").format(-1.5) == "s.-01.5.exr"


def test_fractional_frame_without_decimals_raises():
    with pytest.raises(OutputError, match="fractional"):
        OutputPattern("shot.####.exr").format(101.5)
    with pytest.raises(OutputError, match="decimals"):
        OutputPattern("shot.####.#.exr").format(101.25)
    with pytest.raises(OutputError):
        OutputPattern("shot.####.exr").validate([1, 1.5])


def test_missing_placeholder():
    pattern = OutputPattern("out/still.exr")
    assert not pattern.has_placeholder
    assert pattern.format(12) == "out/still.exr"
    pattern.validate([12])  # one frame is fine
    pattern.validate([12, 12])  # the same frame twice writes the same file
    with pytest.raises(OutputError) as info:
        pattern.validate([1, 2, 3])
    assert "needs a # frame placeholder to render 3 frames" in str(info.value)


def test_paths_for_frames():
    assert OutputPattern("a.##.png").paths(parse_frame_spec("1:3")) == ["a.01.png", "a.02.png", "a.03.png"]


def test_two_placeholders_rejected():
    with pytest.raises(OutputError, match="more than one"):
        OutputPattern("out/##/shot.####.exr")


def test_aov_path():
    assert aov_path("out/shot.0101.exr", "color") == "out/shot.0101.exr"
    assert aov_path("out/shot.0101.exr", "depth") == "out/shot.0101.depth.exr"
    assert aov_path("shot.exr", "normal") == "shot.normal.exr"
    assert aov_path("out.v2/shot", "depth") == "out.v2/shot.depth"
    assert aov_path("shot.0001.png", "primvars:st") == "shot.0001.primvars_st.png"
    with pytest.raises(OutputError):
        aov_path("shot.exr", "")
