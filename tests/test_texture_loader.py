"""hdfx.textures.loader: resolve and decode texture files into float pixels, checked by value.

Every image is written into tmp_path here (OpenImageIO / numpy / a tiny JPEG encoder for
CMYK, which OIIO cannot write); the only shared file read is the usd-wg CMYK JPEG, and only
when it exists.  Arrays handed to ``_write`` are in FILE order (row 0 = top row); loaded
``pixels`` are bottom row first.
"""
from __future__ import annotations

import hashlib
import logging
import os
import time
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from OpenImageIO import ImageBufAlgo
from pxr import Sdf, Usd, UsdShade, UsdUtils

from hdfx.textures import (
    TextureError,
    TextureImage,
    TextureRequest,
    load,
    resolve,
    srgb_to_linear,
    texture_cache_dir,
)

USD_WG_TEXTURES = (Path(__file__).resolve().parents[2] / "shared" / "usd-wg" / "test_assets"
                   / "TextureFileFormatTests")


def _write(path: Path, pixels: np.ndarray, pixel_type: str | None = None,
           **attributes: object) -> Path:
    """Write ``pixels`` (H, W[, C], file order) with OIIO, alpha stored as given."""
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, pixel_type or str(pixels.dtype))
    spec.attribute("oiio:UnassociatedAlpha", 1)
    for name, value in attributes.items():
        spec.attribute(name, value)
    out = oiio.ImageOutput.create(str(path))
    assert out is not None, oiio.geterror()
    assert out.open(str(path), spec), out.geterror()
    assert out.write_image(np.ascontiguousarray(pixels)), out.geterror()
    out.close()
    return path


def _load1(path: Path | str, color_space: str = "auto", anchor: str | None = None,
           max_size: int | None = None) -> TextureImage:
    image = load(TextureRequest(str(path), anchor, color_space, max_size))
    assert isinstance(image, TextureImage)
    assert image.pixels.dtype == np.float32 and image.pixels.flags.c_contiguous
    return image


def _expected_srgb(code: int) -> float:
    c = code / 255.0
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


# --- a minimal baseline JPEG encoder (solid 8x8 colour, any component count) ----------------
# OIIO writes JPEGs as grey or RGB only, so CMYK test files are encoded here: one 8x8 block
# per component, a quantisation table of ones (DC = 8 * (v - 128) decodes exactly to v), the
# standard DC Huffman table and an AC table holding only end-of-block.

_DC_BITS = [0, 1, 5, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0]
_AC_BITS = [1] + [0] * 15


def _huffman(bits: list[int], values: list[int]) -> dict[int, str]:
    codes, code, k = {}, 0, 0
    for length in range(1, 17):
        for _ in range(bits[length - 1]):
            codes[values[k]] = format(code, f"0{length}b")
            code, k = code + 1, k + 1
        code <<= 1
    return codes


def _solid_jpeg(samples: list[int], adobe_marker: bool) -> bytes:
    n = len(samples)

    def segment(marker: int, payload: bytes) -> bytes:
        return bytes([0xFF, marker]) + (len(payload) + 2).to_bytes(2, "big") + payload

    head = b"\xff\xd8"
    if adobe_marker:  # APP14 "Adobe", version 100, flags 0, transform 0 (plain CMYK)
        head += segment(0xEE, b"Adobe\x00\x64\x00\x00\x00\x00\x00")
    head += segment(0xDB, b"\x00" + bytes([1] * 64))
    head += segment(0xC0, bytes([8, 0, 8, 0, 8, n])
                    + b"".join(bytes([i + 1, 0x11, 0]) for i in range(n)))
    head += segment(0xC4, b"\x00" + bytes(_DC_BITS) + bytes(range(12)))
    head += segment(0xC4, b"\x10" + bytes(_AC_BITS) + b"\x00")
    head += segment(0xDA, bytes([n]) + b"".join(bytes([i + 1, 0]) for i in range(n))
                    + bytes([0, 63, 0]))
    dc, ac = _huffman(_DC_BITS, list(range(12))), _huffman(_AC_BITS, [0])
    bits = ""
    for value in samples:
        diff = 8 * (int(value) - 128)
        size = abs(diff).bit_length()
        bits += dc[size]
        if size:
            bits += format(diff if diff > 0 else diff + (1 << size) - 1, f"0{size}b")
        bits += ac[0]
    bits += "1" * (-len(bits) % 8)
    scan = bytearray()
    for i in range(0, len(bits), 8):
        scan.append(int(bits[i:i + 8], 2))
        if scan[-1] == 0xFF:
            scan.append(0)
    return head + bytes(scan) + b"\xff\xd9"


# --- 8-bit PNG and the sRGB decode ------------------------------------------------------------

def test_png8_rgb_srgb_decode_exact(tmp_path):
    codes = np.array([0, 10, 11, 128, 200, 255], dtype=np.uint8)
    img = np.repeat(codes[None, :, None], 3, axis=2)  # 1 x 6 x 3
    image = _load1(_write(tmp_path / "rgb.png", img))
    assert image.channels == 3 and image.pixels.shape == (1, 6, 3)
    assert image.source_color_space == "sRGB" and image.linear is True
    assert abs(image.pixels[0, 3, 0] - 0.2158605) < 1e-6
    expected = np.array([_expected_srgb(int(c)) for c in codes], dtype=np.float32)
    np.testing.assert_array_equal(image.pixels[0, :, 1], expected)
    assert image.pixels[0, 1, 2] == np.float32(10 / 255 / 12.92)  # linear toe segment
    assert image.sanitized == 0 and image.mip_levels is None and image.wrap_metadata is None


def test_png8_rgba_alpha_is_never_decoded_and_stays_straight(tmp_path):
    img = np.array([[[128, 200, 255, 128], [200, 10, 0, 0]]], dtype=np.uint8)
    image = _load1(_write(tmp_path / "rgba.png", img))
    assert image.channels == 4 and image.source_color_space == "sRGB"
    px = image.pixels[0]
    assert px[0, 3] == np.float32(128) / np.float32(255)
    assert abs(px[0, 0] - 0.2158605) < 1e-6
    # colour under alpha 0 is kept (unassociated), not premultiplied away
    assert abs(px[1, 0] - _expected_srgb(200)) < 1e-6 and px[1, 3] == 0.0


def test_png8_raw_request_is_code_over_255(tmp_path):
    img = np.full((2, 2, 3), 128, dtype=np.uint8)
    image = _load1(_write(tmp_path / "raw.png", img), "raw")
    assert image.source_color_space == "raw" and image.linear is False
    np.testing.assert_array_equal(image.pixels, np.float32(128) / np.float32(255))


def test_orientation_red_top_row_becomes_last_row(tmp_path):
    img = np.zeros((4, 3, 3), dtype=np.uint8)
    img[0] = (255, 0, 0)  # top row of the file
    img[3] = (0, 0, 255)  # bottom row of the file
    image = _load1(_write(tmp_path / "flip.png", img), "raw")
    np.testing.assert_array_equal(image.pixels[-1], np.tile([1, 0, 0], (3, 1)))
    np.testing.assert_array_equal(image.pixels[0], np.tile([0, 0, 1], (3, 1)))


@pytest.mark.parametrize("name", ["tall.png", "tall.tif", "tall.exr"])
def test_every_row_lands_flipped_across_decode_bands(tmp_path, name):
    rows = np.arange(601, dtype=np.uint16)  # several decode bands, the last one partial
    img = np.repeat(np.stack([rows, 65535 - rows, rows], -1)[:, None, :], 5, axis=1)
    image = _load1(_write(tmp_path / name, img, "uint16" if name != "tall.exr" else "float"))
    got = image.pixels[:, 2, 0]
    expected = rows[::-1].astype(np.float32) / np.float32(65535)
    if name == "tall.exr":
        np.testing.assert_allclose(got, expected, rtol=1e-6)
    else:
        np.testing.assert_array_equal(got, expected)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_grayscale_and_grayscale_alpha_channel_counts(tmp_path, dtype):
    top = np.iinfo(dtype).max
    gray = np.array([[0, top // 2], [top, 7]], dtype=dtype)
    image = _load1(_write(tmp_path / "g.png", gray))
    assert image.channels == 1 and image.pixels.shape == (2, 2, 1)
    assert image.source_color_space == "raw"  # auto: single channel is data
    np.testing.assert_array_equal(image.pixels[1, :, 0],
                                  np.array([0, top // 2], np.float32) / np.float32(top))

    ga = np.stack([gray, np.full_like(gray, top // 3)], axis=-1)
    image = _load1(_write(tmp_path / "ga.png", ga))
    assert image.channels == 2 and image.pixels.shape == (2, 2, 2)
    assert image.source_color_space == "raw"
    np.testing.assert_array_equal(image.pixels[0, 0], np.array([top, top // 3], np.float32)
                                  / np.float32(top))
    # explicit sRGB decodes the grey channel, never the alpha channel
    image = _load1(tmp_path / "ga.png", "sRGB")
    assert image.linear is True
    assert abs(image.pixels[1, 1, 0] - srgb_to_linear(np.float64(top // 2) / top)) < 1e-6
    assert image.pixels[1, 1, 1] == np.float32(top // 3) / np.float32(top)


# --- 16-bit, float, HDR, TIFF ---------------------------------------------------------------

def test_png16_auto_is_raw_and_exact(tmp_path):
    values = np.array([0, 1, 257, 32768, 65534, 65535], dtype=np.uint16)
    img = np.stack([values, values[::-1], values, np.full_like(values, 40000)], -1)[None]
    image = _load1(_write(tmp_path / "16.png", img))
    assert image.channels == 4 and image.source_color_space == "raw" and image.linear is False
    expected = values.astype(np.float32) / np.float32(65535)
    np.testing.assert_array_equal(image.pixels[0, :, 0], expected)
    np.testing.assert_array_equal(image.pixels[0, :, 1], expected[::-1])


def test_png16_explicit_srgb_decodes_colour_only(tmp_path):
    img = np.array([[[32768, 0, 65535, 32768]]], dtype=np.uint16)
    image = _load1(_write(tmp_path / "16s.png", img), "sRGB")
    assert image.linear is True and image.source_color_space == "sRGB"
    assert abs(image.pixels[0, 0, 0] - srgb_to_linear(32768 / 65535)) < 1e-6
    assert image.pixels[0, 0, 3] == np.float32(32768) / np.float32(65535)


def test_exr_float_and_half_exact(tmp_path):
    rng = np.random.default_rng(7)
    data = (rng.standard_normal((5, 7, 4)) * 100).astype(np.float32)
    image = _load1(_write(tmp_path / "f.exr", data, "float"))
    assert image.source_color_space == "raw" and image.linear is True
    np.testing.assert_array_equal(image.pixels, data[::-1])

    half = np.array([[[0.5, -2.0, 65504.0], [1e-3, 0.1, 3.0]]], dtype=np.float16)
    image = _load1(_write(tmp_path / "h.exr", half, "half"))
    assert image.channels == 3
    np.testing.assert_array_equal(image.pixels, half[::-1].astype(np.float32))


def test_exr_nan_inf_sanitised_and_counted(tmp_path):
    data = np.full((3, 4, 3), 0.25, dtype=np.float32)
    data[0, 0] = (np.nan, 0.5, 0.5)   # one texel, one bad channel
    data[1, 2] = (np.inf, -np.inf, np.nan)
    data[2, 3, 1] = 1e5               # a bright but finite texel is kept
    image = _load1(_write(tmp_path / "nan.exr", data, "float"))
    assert image.sanitized == 2
    assert np.isfinite(image.pixels).all()
    top_down = image.pixels[::-1]
    np.testing.assert_array_equal(top_down[0, 0], [0.0, 0.5, 0.5])
    np.testing.assert_array_equal(top_down[1, 2], [0.0, 0.0, 0.0])
    assert top_down[2, 3, 1] == np.float32(1e5)
    assert (top_down == 0.25).sum() == data.size - 7


def test_exr_data_window_is_placed_in_display_window(tmp_path):
    data = np.ones((2, 2, 3), dtype=np.float32)
    path = tmp_path / "window.exr"
    spec = oiio.ImageSpec(2, 2, 3, "float")
    spec.x, spec.y = 1, 1
    spec.full_x, spec.full_y, spec.full_width, spec.full_height = 0, 0, 4, 4
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    assert out.write_image(data)
    out.close()
    image = _load1(path)
    assert image.pixels.shape == (4, 4, 3)
    top_down = image.pixels[::-1, :, 0]
    expected = np.zeros((4, 4))
    expected[1:3, 1:3] = 1
    np.testing.assert_array_equal(top_down, expected)


def test_radiance_hdr_round_trip(tmp_path):
    data = np.array([[[1.0, 0.5, 0.25], [4.0, 2.0, 1.0]], [[0.1, 0.2, 0.3], [100.0, 50.0, 25.0]]],
                    dtype=np.float32)
    image = _load1(_write(tmp_path / "sky.hdr", data, "float"))
    assert image.channels == 3 and image.linear is True and image.source_color_space == "raw"
    # RGBE keeps 8 mantissa bits per channel relative to the largest channel
    np.testing.assert_allclose(image.pixels, data[::-1], rtol=1 / 64)


def test_tiff_formats_and_wrap_metadata(tmp_path):
    rgba = np.array([[[128, 64, 255, 128], [0, 0, 0, 255]]], dtype=np.uint8)
    image = _load1(_write(tmp_path / "a.tif", rgba, wrapmodes="periodic,clamp"))
    assert image.channels == 4 and image.source_color_space == "sRGB"
    assert abs(image.pixels[0, 0, 0] - 0.2158605) < 1e-6
    assert image.pixels[0, 0, 3] == np.float32(128) / np.float32(255)  # unassociated alpha
    assert image.wrap_metadata == ("repeat", "clamp")

    data = np.arange(12, dtype=np.float32).reshape(2, 2, 3) / 7
    image = _load1(_write(tmp_path / "f.tif", data, "float", wrapmodes="mirror,black"))
    np.testing.assert_array_equal(image.pixels, data[::-1])
    assert image.wrap_metadata == ("mirror", "black")

    image = _load1(_write(tmp_path / "d.tif", data, "float", wrapmodes="default,default"))
    assert image.wrap_metadata is None


# --- JPEG, including CMYK -------------------------------------------------------------------

def test_jpeg_rgb_and_grayscale(tmp_path):
    rgb = np.zeros((16, 16, 3), dtype=np.uint8)
    rgb[...] = (128, 64, 200)
    image = _load1(_write(tmp_path / "c.jpg", rgb, Compression="jpeg:100"))
    assert image.channels == 3 and image.source_color_space == "sRGB"
    decoded = np.array([_expected_srgb(c) for c in (128, 64, 200)])
    tolerance = max(_expected_srgb(201) - _expected_srgb(200), 1e-6)  # lossy: +-1 code
    np.testing.assert_allclose(image.pixels[8, 8], decoded, atol=tolerance)

    gray = np.full((16, 16), 90, dtype=np.uint8)
    image = _load1(_write(tmp_path / "g.jpg", gray, Compression="jpeg:100"))
    assert image.channels == 1 and image.source_color_space == "raw"
    assert abs(image.pixels[3, 3, 0] * 255 - 90) <= 1


def test_cmyk_jpeg_with_adobe_marker_becomes_rgb(tmp_path):
    # Adobe CMYK stores inverted samples: stored (C, M, Y, K) = (255, 128, 0, 200) is
    # R = 255*(255/255)*(200/255) = 200, G = 128*200/255 = 100.4 -> 100, B = 0.
    path = tmp_path / "cmyk.jpg"
    path.write_bytes(_solid_jpeg([255, 128, 0, 200], adobe_marker=True))
    image = _load1(path, "raw")
    assert image.channels == 3 and image.pixels.shape == (8, 8, 3)
    expected = np.array([200, 100, 0], np.float32) / np.float32(255)
    np.testing.assert_array_equal(image.pixels.reshape(-1, 3), np.tile(expected, (64, 1)))
    assert image.warnings == []
    assert _load1(path).source_color_space == "sRGB"  # 8-bit 3-channel after conversion


def test_cmyk_jpeg_without_adobe_marker_warns(tmp_path, caplog):
    path = tmp_path / "plain_cmyk.jpg"
    path.write_bytes(_solid_jpeg([255, 128, 0, 200], adobe_marker=False))
    with caplog.at_level(logging.WARNING, logger="hdfx.textures.loader"):
        image = _load1(path, "raw")
    assert image.channels == 3
    assert len(image.warnings) == 1 and "Adobe" in image.warnings[0]
    assert "plain_cmyk.jpg" in image.warnings[0]
    assert any("plain_cmyk.jpg" in r.getMessage() for r in caplog.records)


@pytest.mark.skipif(not (USD_WG_TEXTURES / "jpeg_cmyk_8-bit.jpg").exists(),
                    reason="usd-wg TextureFileFormatTests corpus not present")
def test_usd_wg_cmyk_jpeg_matches_its_rgb_sibling():
    cmyk = _load1(USD_WG_TEXTURES / "jpeg_cmyk_8-bit.jpg", "raw")
    rgb = _load1(USD_WG_TEXTURES / "jpeg_rgb_8-bit.jpg", "raw")
    assert cmyk.channels == 3 and cmyk.warnings == []
    assert cmyk.pixels.shape == rgb.pixels.shape
    # Without the CMYK ICC profile colours shift (SWOP cannot print pure green), but an
    # inverted or channel-swapped decode would be far off.
    assert float(np.abs(cmyk.pixels - rgb.pixels).mean()) < 0.15
    assert _load1(USD_WG_TEXTURES / "jpeg_cmyk_8-bit.jpg").source_color_space == "sRGB"


# --- MIP-mapped files and the size cap ------------------------------------------------------

def _make_tx(path: Path, data: np.ndarray, wrap: str | None = None) -> Path:
    config = oiio.ImageSpec()
    config.attribute("maketx:filtername", "box")
    if wrap:
        config.attribute("wrapmodes", wrap)
    assert ImageBufAlgo.make_texture(oiio.MakeTxTexture, oiio.ImageBuf(data), str(path),
                                     config), oiio.geterror()
    return path


@pytest.mark.parametrize("name", ["t.tx", "t.exr"])
def test_mipmapped_files_return_their_own_levels(tmp_path, name):
    rng = np.random.default_rng(3)
    data = rng.random((32, 64, 3)).astype(np.float32)  # H=32, W=64
    image = _load1(_make_tx(tmp_path / name, data, "periodic,mirror"))
    assert image.mip_levels is not None and image.mip_levels[0] is image.pixels
    assert [m.shape[:2] for m in image.mip_levels] == [(32, 64), (16, 32), (8, 16), (4, 8),
                                                      (2, 4), (1, 2), (1, 1)]
    np.testing.assert_array_equal(image.pixels, data[::-1])
    # level 1 is the file's 2x2 box average, in the same (flipped) orientation
    box = image.pixels.reshape(16, 2, 32, 2, 3).mean(axis=(1, 3))
    np.testing.assert_allclose(image.mip_levels[1], box, atol=1e-5)
    assert image.wrap_metadata == ("repeat", "mirror")


def test_max_size_picks_the_fitting_mip_level(tmp_path):
    data = np.random.default_rng(4).random((32, 64, 3)).astype(np.float32)
    image = _load1(_make_tx(tmp_path / "cap.tx", data), max_size=16)
    assert image.pixels.shape == (8, 16, 3)
    assert [m.shape[:2] for m in image.mip_levels] == [(8, 16), (4, 8), (2, 4), (1, 2), (1, 1)]


@pytest.mark.parametrize("max_size, shape, stripe_tol", [
    (16, (10, 16, 4), 1e-6),   # 2x2 averages only
    (12, (8, 12, 4), 1e-5),    # 2x2 averages, then OIIO resize for the last factor
    # OIIO resize only (factor 0.625): Blackman-Harris at its default width keeps ~17% of
    # these 1-texel stripes, which beat against the new grid
    (40, (25, 40, 4), 0.09),
])
def test_max_size_downsamples_with_a_filter(tmp_path, max_size, shape, stripe_tol):
    img = np.zeros((40, 64, 4), dtype=np.uint8)
    img[...] = (128, 0, 255, 200)
    img[:, ::2, 1] = 255  # 1-texel stripes: a filtered downsample averages them
    image = _load1(_write(tmp_path / "big.png", img), max_size=max_size)
    assert image.pixels.shape == shape
    np.testing.assert_allclose(image.pixels[..., 0], _expected_srgb(128), atol=1e-6)
    np.testing.assert_allclose(image.pixels[..., 3], 200 / 255, atol=1e-6)
    # averaged in linear light: the stripes (1.0 and 0.0) become ~0.5, not sRGB(127.5)
    np.testing.assert_allclose(image.pixels[2:-2, 2:-2, 1], 0.5, atol=stripe_tol)
    assert image.pixels.min() >= 0.0 and image.pixels.max() <= 1.0


def test_max_size_at_or_above_the_image_size_changes_nothing(tmp_path):
    img = np.random.default_rng(2).integers(0, 256, (40, 64, 3), dtype=np.uint8)
    path = _write(tmp_path / "keep.png", img)
    np.testing.assert_array_equal(_load1(path, max_size=64).pixels, _load1(path).pixels)


# --- UDIM, usdz, anchoring ------------------------------------------------------------------

def test_udim_tiles_are_discovered_and_loaded(tmp_path):
    tiles = {1001: 10, 1002: 20, 1011: 30, 1100: 40}
    (tmp_path / "tex").mkdir()
    for tile, value in tiles.items():
        _write(tmp_path / "tex" / f"albedo.{tile}.png", np.full((2, 2, 3), value, np.uint8))
    _write(tmp_path / "tex" / "albedo.1101.png", np.zeros((2, 2, 3), np.uint8))  # not a tile
    layer = str(tmp_path / "scene.usda")
    request = TextureRequest("./tex/albedo.<UDIM>.png", layer, "raw")
    found = resolve(request)
    assert [t for t, _ in found] == sorted(tiles)
    assert all(Path(p) == tmp_path / "tex" / f"albedo.{t}.png" for t, p in found)
    images = load(request)
    assert isinstance(images, dict) and sorted(images) == sorted(tiles)
    for tile, value in tiles.items():
        assert images[tile].pixels[0, 0, 0] == np.float32(value) / np.float32(255)
    assert len({im.content_hash for im in images.values()}) == len(tiles)


def test_udim_without_tiles_raises(tmp_path):
    with pytest.raises(TextureError, match=r"nothing\.<UDIM>\.png.*UDIM"):
        load(TextureRequest("./nothing.<UDIM>.png", str(tmp_path / "scene.usda")))


def test_relative_paths_anchor_to_the_layer(tmp_path):
    (tmp_path / "assets" / "maps").mkdir(parents=True)
    _write(tmp_path / "assets" / "maps" / "m.png", np.full((1, 1, 3), 255, np.uint8))
    layer = str(tmp_path / "assets" / "shots" / "shot.usda")
    image = _load1("../maps/m.png", anchor=layer)
    assert Path(image.resolved_path) == tmp_path / "assets" / "maps" / "m.png"
    image = _load1("maps/m.png", anchor=str(tmp_path / "assets" / "root.usda"))
    assert Path(image.resolved_path) == tmp_path / "assets" / "maps" / "m.png"


def _make_usdz(tmp_path: Path) -> tuple[Path, bytes]:
    src = tmp_path / "src"
    (src / "textures").mkdir(parents=True)
    img = np.zeros((4, 2, 3), dtype=np.uint8)
    img[0] = (255, 0, 0)
    png = _write(src / "textures" / "a.png", img)
    stage = Usd.Stage.CreateNew(str(src / "scene.usda"))
    shader = UsdShade.Shader.Define(stage, "/Looks/Tex")
    shader.CreateIdAttr("UsdUVTexture")
    shader.CreateInput("file", Sdf.ValueTypeNames.Asset).Set("./textures/a.png")
    stage.Save()
    package = tmp_path / "pkg.usdz"
    assert UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(src / "scene.usda")), str(package))
    return package, png.read_bytes()


def test_usdz_member_loads_through_the_resolver(tmp_path, monkeypatch):
    monkeypatch.setenv("HDFX_CACHE_DIR", str(tmp_path / "cache"))
    package, png_bytes = _make_usdz(tmp_path)
    (tmp_path / "src" / "textures" / "a.png").unlink()  # only the packaged copy remains

    for anchor in (str(package), f"{package}[scene.usda]"):
        image = _load1("./textures/a.png", "raw", anchor=anchor)
        assert image.resolved_path == f"{package}[textures/a.png]"
        assert image.content_hash == hashlib.sha1(png_bytes).hexdigest()
        assert image.pixels.shape == (4, 2, 3)
        np.testing.assert_array_equal(image.pixels[-1], [[1, 0, 0], [1, 0, 0]])
        np.testing.assert_array_equal(image.pixels[0], np.zeros((2, 3)))
    assert list(texture_cache_dir().glob("*.png")) == [
        tmp_path / "cache" / "textures" / f"{image.content_hash}.png"]

    # the way the scene delegate gets it: the authored value and the layer that authored it
    stage = Usd.Stage.Open(str(package))
    attr = stage.GetPrimAtPath("/Looks/Tex").GetAttribute("inputs:file")
    authored = attr.GetPropertyStack()[0]
    image = _load1(authored.default.path, "raw", anchor=authored.layer.identifier)
    assert image.resolved_path == f"{package}[textures/a.png]"
    # and the fully packaged path as Ar presents it
    assert _load1(f"{package}[textures/a.png]").content_hash == image.content_hash


def test_udim_tiles_inside_a_usdz(tmp_path):
    src = tmp_path / "src"
    (src / "tex").mkdir(parents=True)
    for tile, value in ((1001, 50), (1012, 60)):
        _write(src / "tex" / f"c.{tile}.png", np.full((2, 2, 3), value, np.uint8))
    stage = Usd.Stage.CreateNew(str(src / "scene.usda"))
    shader = UsdShade.Shader.Define(stage, "/Looks/Tex")
    shader.CreateInput("file", Sdf.ValueTypeNames.Asset).Set("./tex/c.<UDIM>.png")
    stage.Save()
    package = tmp_path / "udim.usdz"
    assert UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(src / "scene.usda")), str(package))
    images = load(TextureRequest("./tex/c.<UDIM>.png", str(package), "raw"))
    assert sorted(images) == [1001, 1012]
    assert images[1012].resolved_path == f"{package}[tex/c.1012.png]"
    assert images[1012].pixels[0, 0, 0] == np.float32(60) / np.float32(255)


def test_usdz_missing_member_raises(tmp_path):
    package, _ = _make_usdz(tmp_path)
    with pytest.raises(TextureError, match=r"textures/nope\.png"):
        load(TextureRequest("./textures/nope.png", str(package)))


# --- errors ---------------------------------------------------------------------------------

def test_missing_file_raises_with_its_name(tmp_path):
    with pytest.raises(TextureError, match=r"missing_albedo\.png.*not found"):
        load(TextureRequest(str(tmp_path / "missing_albedo.png"), None))
    with pytest.raises(TextureError, match=r"gone\.png.*scene\.usda"):
        load(TextureRequest("./gone.png", str(tmp_path / "scene.usda")))


@pytest.mark.parametrize("name, content", [
    ("noise.png", os.urandom(2048)),
    ("empty.png", b""),
    ("fake.exr", b"this is not an exr file at all"),
])
def test_corrupt_file_raises_with_its_name(tmp_path, name, content):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(TextureError, match=name.replace(".", r"\.")) as info:
        load(TextureRequest(str(path), None))
    assert "\n" not in str(info.value)


def test_truncated_files_raise(tmp_path):
    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, (256, 256, 3), dtype=np.uint8)
    for name in ("cut.png", "cut.exr"):
        full = _write(tmp_path / name, img if name.endswith("png") else img / 255.0,
                      "uint8" if name.endswith("png") else "half")
        data = full.read_bytes()
        full.write_bytes(data[: len(data) // 2])
        with pytest.raises(TextureError, match=name.replace(".", r"\.")) as info:
            load(TextureRequest(str(full), None))
        assert "unknown OpenImageIO error" not in str(info.value)  # OIIO's reason is kept


def test_more_than_four_channels_keeps_the_first_four(tmp_path):
    data = np.arange(2 * 2 * 5, dtype=np.float32).reshape(2, 2, 5)
    image = _load1(_write(tmp_path / "five.exr", data, "float"))
    assert image.channels == 4 and image.pixels.shape == (2, 2, 4)
    assert len(image.warnings) == 1 and "5 channels" in image.warnings[0]


def test_concurrent_loads_agree(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(9)
    paths = [_write(tmp_path / f"c{i}.png", rng.integers(0, 256, (300, 200, 4), np.uint8))
             for i in range(4)]
    alone = [_load1(p).pixels for p in paths]
    with ThreadPoolExecutor(4) as pool:
        together = list(pool.map(lambda p: _load1(p).pixels, paths * 2))
    for i, pixels in enumerate(together):
        np.testing.assert_array_equal(pixels, alone[i % 4])


def test_request_validation():
    with pytest.raises(ValueError):
        TextureRequest("a.png", None, "linear")
    with pytest.raises(ValueError):
        TextureRequest("a.png", None, "auto", 0)
    with pytest.raises(TextureError):
        TextureRequest("", None)


# --- hashing --------------------------------------------------------------------------------

def test_content_hash_is_stable_and_content_addressed(tmp_path):
    a = _write(tmp_path / "a.png", np.full((3, 3, 3), 5, np.uint8))
    b = _write(tmp_path / "b.png", np.full((3, 3, 3), 6, np.uint8))
    a_copy = tmp_path / "sub" / "a_copy.png"
    a_copy.parent.mkdir()
    a_copy.write_bytes(a.read_bytes())
    first, again = _load1(a), _load1(a)
    assert first.content_hash == again.content_hash == hashlib.sha1(a.read_bytes()).hexdigest()
    assert _load1(a_copy).content_hash == first.content_hash
    assert _load1(b).content_hash != first.content_hash
    assert first.load_ms > 0


def test_srgb_to_linear_is_the_piecewise_curve():
    x = np.array([0.0, 0.04045, 0.0405, 0.5, 1.0, -0.5])
    expected = [0.0, 0.04045 / 12.92, ((0.0405 + 0.055) / 1.055) ** 2.4,
                ((0.5 + 0.055) / 1.055) ** 2.4, 1.0, -(((0.5 + 0.055) / 1.055) ** 2.4)]
    np.testing.assert_allclose(srgb_to_linear(x), expected, rtol=0, atol=1e-15)


# --- speed ----------------------------------------------------------------------------------

@pytest.mark.slow
def test_2k_rgba_png_decodes_exactly_and_prints_its_load_time(tmp_path):
    """A 2048x2048 RGBA8 PNG decodes to the written codes (sRGB colour, linear alpha,
    bottom row first) on every one of five loads; the load time is printed as a figure
    (run with -s), never asserted: speed is for benchmarks, not tests."""
    y, x = np.mgrid[0:2048, 0:2048]
    rng = np.random.default_rng(0)
    img = np.stack([(x // 8) % 256, (y // 8) % 256, ((x + y) // 16) % 256,
                    np.full_like(x, 200)], -1)
    img = (img + rng.integers(0, 8, img.shape)).astype(np.uint8)
    path = _write(tmp_path / "2k.png", img)
    lut = np.array([_expected_srgb(c) for c in range(256)], np.float32)
    expected = np.concatenate([lut[img[::-1, :, :3]], img[::-1, :, 3:] / np.float32(255.0)],
                              -1)
    times = []
    for _ in range(5):
        start = time.perf_counter()
        image = _load1(path, "sRGB")
        times.append((time.perf_counter() - start) * 1000)
        assert image.pixels.shape == (2048, 2048, 4)
        np.testing.assert_allclose(image.pixels, expected, rtol=0, atol=2e-6)
    print(f"2048x2048 RGBA8 PNG: best {min(times):.0f} ms, median {np.median(times):.0f} ms")
