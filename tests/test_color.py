"""Display transforms (hdfx.output.color) with real OCIO configs."""

from __future__ import annotations

import numpy as np
import pytest

from hdfx.errors import ColorConfigError, HdfxError
from hdfx.output.color import DEFAULT_OCIO_CONFIG, ColorCorrection, srgb_encode

STUDIO = "ocio://studio-config-v4.0.0_aces-v2.0_ocio-v2.5"


def _srgb(x: float) -> float:
    return 12.92 * x if x <= 0.0031308 else 1.055 * x ** (1 / 2.4) - 0.055


def _grey(value: float, alpha: float = 1.0) -> np.ndarray:
    return np.array([[[value * alpha, value * alpha, value * alpha, alpha]]], np.float32)


def _ramp(n: int = 64) -> np.ndarray:
    values = np.geomspace(1e-4, 16.0, n).astype(np.float32)
    rgba = np.ones((1, n, 4), np.float32)
    rgba[0, :, :3] = values[:, np.newaxis]
    return rgba


# -- sRGB / disabled -----------------------------------------------------------------


@pytest.mark.parametrize("x", [0.0, 0.001, 0.0031308, 0.0031309, 0.18, 0.5, 1.0])
def test_srgb_formula(x):
    out = ColorCorrection("sRGB").apply(_grey(x))
    assert out[0, 0, 0] == pytest.approx(_srgb(x), abs=2e-7)
    assert out[0, 0, 3] == 1.0


def test_srgb_known_values():
    out = srgb_encode(np.array([0.0031308, 0.5, 1.0]))
    assert out[0] == pytest.approx(0.0404499, abs=1e-6)
    assert out[1] == pytest.approx(0.7353570, abs=1e-6)
    assert out[2] == pytest.approx(1.0, abs=1e-7)


def test_srgb_clips_before_encoding():
    out = ColorCorrection("sRGB").apply(np.array([[[-0.5, 4.0, 0.5, 1.0]]], np.float32))
    assert out[0, 0].tolist() == pytest.approx([0.0, 1.0, _srgb(0.5), 1.0], abs=1e-6)


def test_unpremultiplies_before_encoding():
    # premultiplied 0.25 at alpha 0.5 is colour 0.5
    out = ColorCorrection("sRGB").apply(_grey(0.5, alpha=0.5))
    assert out[0, 0, 0] == pytest.approx(_srgb(0.5), abs=1e-6)
    assert out[0, 0, 3] == 0.5
    over_black = ColorCorrection("sRGB").apply(_grey(0.5, alpha=0.5), straight_alpha=False)
    assert over_black[0, 0, 0] == pytest.approx(_srgb(0.25), abs=1e-6)
    # zero alpha: colour left as is (not divided by zero)
    zero = ColorCorrection("sRGB").apply(np.array([[[0.0, 0.0, 0.0, 0.0]]], np.float32))
    assert zero.tolist() == [[[0.0, 0.0, 0.0, 0.0]]]


def test_disabled_clips_only():
    out = ColorCorrection("disabled").apply(np.array([[[0.18, 1.7, -1.0, 1.0]]], np.float32))
    assert out[0, 0].tolist() == pytest.approx([0.18, 1.0, 0.0, 1.0])
    assert ColorCorrection("disabled").describe() == {"mode": "disabled"}


def test_three_channels_accepted():
    out = ColorCorrection("sRGB").apply(np.full((2, 3, 3), 0.5, np.float32))
    assert out.shape == (2, 3, 3)
    assert np.allclose(out, _srgb(0.5), atol=1e-6)


@pytest.mark.parametrize("mode", ["disabled", "sRGB", "openColorIO"])
def test_nan_and_inf_stay_finite(mode):
    bad = np.array(
        [[[np.nan, np.inf, -np.inf, 1.0], [0.5, 0.5, 0.5, np.nan], [np.inf, np.inf, np.inf, np.inf],
          [np.nan, np.nan, np.nan, 0.5]]],
        np.float32,
    )
    out = ColorCorrection(mode).apply(bad)
    assert np.isfinite(out).all()
    assert out.min() >= 0.0 and out.max() <= 1.0
    if mode != "openColorIO":
        assert out[0, 0, :3].tolist() == [0.0, 1.0, 0.0]  # NaN -> 0, +Inf -> 1, -Inf -> 0
    assert out[0, 1, 3] == 0.0  # NaN alpha -> 0


def test_unknown_mode():
    with pytest.raises(ColorConfigError, match="openColorIO"):
        ColorCorrection("filmic")


def test_ocio_options_need_ocio_mode():
    with pytest.raises(ColorConfigError, match="view"):
        ColorCorrection("sRGB", view="Raw")


# -- OpenColorIO -----------------------------------------------------------------


def test_default_config_is_pinned(monkeypatch):
    monkeypatch.delenv("OCIO", raising=False)
    assert "latest" not in DEFAULT_OCIO_CONFIG
    cc = ColorCorrection("openColorIO")
    info = cc.describe()
    assert info["config"] == "studio-config-v4.0.0_aces-v2.0_ocio-v2.5"
    assert info["config_source"] == STUDIO
    assert info["display"] == "sRGB - Display"
    assert info["view"] == "ACES 2.0 - SDR 100 nits (Rec.709)"
    assert info["source_space"] == "Linear Rec.709 (sRGB)"
    assert info["source_space_verified"] is True


def test_aces_view_mid_grey_and_monotone(monkeypatch):
    monkeypatch.delenv("OCIO", raising=False)
    cc = ColorCorrection("openColorIO", STUDIO, "sRGB - Display", "ACES 2.0 - SDR 100 nits (Rec.709)")
    grey = cc.apply(_grey(0.18))[0, 0]
    # ACES 2.0 SDR puts 18% grey a little below sRGB's 0.46 (measured 0.349)
    assert 0.30 < grey[0] < 0.40
    assert grey[0] == pytest.approx(grey[1], abs=1e-4) == pytest.approx(grey[2], abs=1e-4)
    assert grey[3] == 1.0
    out = cc.apply(_ramp())[0, :, 0]
    assert np.all(np.diff(out) > 0)
    assert out[0] < 0.05 and out[-1] > 0.9 and out.max() <= 1.0


def test_untonemapped_view_equals_srgb_formula(monkeypatch):
    monkeypatch.delenv("OCIO", raising=False)
    cc = ColorCorrection("openColorIO", STUDIO, "sRGB - Display", "Un-tone-mapped")
    values = np.array([0.001, 0.0031308, 0.18, 0.5, 0.9], np.float32)
    rgba = np.ones((1, len(values), 4), np.float32)
    rgba[0, :, :3] = values[:, np.newaxis]
    out = cc.apply(rgba)[0, :, 0]
    assert out == pytest.approx([_srgb(float(v)) for v in values], abs=2e-4)


def test_processor_reused_across_frames(monkeypatch):
    monkeypatch.delenv("OCIO", raising=False)
    cc = ColorCorrection("openColorIO")
    first = cc.apply(_grey(0.18))
    second = cc.apply(_grey(0.18))
    assert np.array_equal(first, second)


def test_unknown_view_lists_names():
    with pytest.raises(ColorConfigError) as info:
        ColorCorrection("openColorIO", STUDIO, "sRGB - Display", "Filmic")
    message = str(info.value)
    assert "'Filmic'" in message
    assert "ACES 2.0 - SDR 100 nits (Rec.709)" in message and "Un-tone-mapped" in message
    assert isinstance(info.value, HdfxError)


def test_unknown_display_lists_names():
    with pytest.raises(ColorConfigError) as info:
        ColorCorrection("openColorIO", STUDIO, "Projector")
    assert "'Projector'" in str(info.value)
    assert "sRGB - Display" in str(info.value) and "Rec.2100-PQ - Display" in str(info.value)


def test_bad_config_path(tmp_path):
    missing = tmp_path / "nope.ocio"
    with pytest.raises(ColorConfigError) as info:
        ColorCorrection("openColorIO", str(missing))
    assert str(missing) in str(info.value)
    assert "\n" not in str(info.value)


# -- user configs ------------------------------------------------------------------

_SIMPLE_CONFIG = """\
ocio_profile_version: 2
roles:
  default: raw
  scene_linear: linear
file_rules:
  - !<Rule> {name: Default, colorspace: default}
displays:
  Monitor:
    - !<View> {name: Gamma, colorspace: gamma22}
    - !<View> {name: Raw, colorspace: raw}
active_displays: []
active_views: []
colorspaces:
  - !<ColorSpace>
    name: raw
    isdata: true
  - !<ColorSpace>
    name: linear
  - !<ColorSpace>
    name: gamma22
    from_scene_reference: !<ExponentTransform> {value: [2.2, 2.2, 2.2, 1], direction: inverse}
"""

_AP1_TO_AP0 = [0.6954522414, 0.1406786965, 0.1638690622, 0, 0.0447945634, 0.8596711185, 0.0955343182, 0,
               -0.0055258826, 0.0040252103, 1.0015006723, 0, 0, 0, 0, 1]
_REC709_TO_AP0 = [0.4397010, 0.3829780, 0.1773350, 0, 0.0897923, 0.8134230, 0.0967616, 0,
                  0.0175440, 0.1115440, 0.8707040, 0, 0, 0, 0, 1]


def _aces_config(with_rec709: bool) -> str:
    text = f"""\
ocio_profile_version: 2
roles:
  default: raw
  aces_interchange: aces
  scene_linear: acescg
file_rules:
  - !<Rule> {{name: Default, colorspace: default}}
displays:
  Monitor:
    - !<View> {{name: Raw, colorspace: raw}}
active_displays: []
active_views: []
colorspaces:
  - !<ColorSpace>
    name: raw
    isdata: true
  - !<ColorSpace>
    name: aces
  - !<ColorSpace>
    name: acescg
    to_scene_reference: !<MatrixTransform> {{matrix: {_AP1_TO_AP0}}}
"""
    if with_rec709:
        text += f"""\
  - !<ColorSpace>
    name: Utility - Linear - sRGB
    to_scene_reference: !<MatrixTransform> {{matrix: {_REC709_TO_AP0}}}
"""
    return text


def test_ocio_env_config_uses_scene_linear_role(tmp_path, monkeypatch):
    config = tmp_path / "simple.ocio"
    config.write_text(_SIMPLE_CONFIG)
    monkeypatch.setenv("OCIO", str(config))
    cc = ColorCorrection("openColorIO")
    info = cc.describe()
    assert info["config_source"] == str(config)
    assert (info["display"], info["view"]) == ("Monitor", "Gamma")
    assert info["source_space"] == "linear"
    assert info["source_space_verified"] is False  # no aces_interchange to check against
    out = cc.apply(_grey(0.18))[0, 0]
    assert out[0] == pytest.approx(0.18 ** (1 / 2.2), abs=1e-4)
    raw = ColorCorrection("openColorIO", view="Raw").apply(_grey(0.18))[0, 0]
    assert raw[0] == pytest.approx(0.18, abs=1e-6)


def test_explicit_config_beats_env(tmp_path, monkeypatch):
    config = tmp_path / "simple.ocio"
    config.write_text(_SIMPLE_CONFIG)
    monkeypatch.setenv("OCIO", str(config))
    assert ColorCorrection("openColorIO", STUDIO).describe()["config_source"] == STUDIO


def test_acescg_scene_linear_role_is_not_taken_for_rec709(tmp_path):
    config = tmp_path / "aces.ocio"
    config.write_text(_aces_config(with_rec709=False))
    with pytest.raises(ColorConfigError, match="no linear Rec.709"):
        ColorCorrection("openColorIO", str(config))


def test_rec709_found_by_name_and_verified_by_matrix(tmp_path):
    config = tmp_path / "aces709.ocio"
    config.write_text(_aces_config(with_rec709=True))
    cc = ColorCorrection("openColorIO", str(config))
    info = cc.describe()
    assert info["source_space"] == "Utility - Linear - sRGB"
    assert info["source_space_verified"] is True


def test_explicit_source_space(tmp_path):
    config = tmp_path / "aces.ocio"
    config.write_text(_aces_config(with_rec709=False))
    cc = ColorCorrection("openColorIO", str(config), source_space="acescg")
    assert cc.describe()["source_space"] == "acescg"
    assert cc.describe()["source_space_verified"] is False
    with pytest.raises(ColorConfigError) as info:
        ColorCorrection("openColorIO", str(config), source_space="sRGB")
    assert "acescg" in str(info.value)
