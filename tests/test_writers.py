"""Image writing through OpenImageIO (hdfx.output.writers), read back with OIIO."""

from __future__ import annotations

import os

import numpy as np
import OpenImageIO as oiio
import pytest
from pxr import Gf

from hdfx.errors import OutputError
from hdfx.output.writers import (
    aov_channel_names,
    check_output_writable,
    quantise,
    temp_path_for,
    write_image,
)


def _read(path, *, unassociated=False, fmt="float"):
    config = oiio.ImageSpec()
    if unassociated:
        config.attribute("oiio:UnassociatedAlpha", 1)
    image = oiio.ImageInput.open(str(path), config)
    assert image is not None, oiio.geterror()
    try:
        spec = image.spec()
        pixels = image.read_image(fmt)
    finally:
        image.close()
    return spec, pixels


def _attrs(spec):
    return {a.name: a for a in spec.extra_attribs}


def _leftovers(folder):
    return [name for name in os.listdir(folder) if ".tmp-" in name]


def _gradient(height=4, width=6):
    rgba = np.zeros((height, width, 4), np.float32)
    rgba[..., 0] = np.linspace(0.0, 2.0, width)[np.newaxis, :]
    rgba[..., 1] = np.linspace(0.0, 1.0, height)[:, np.newaxis]
    rgba[..., 2] = 0.25
    rgba[..., 3] = 0.5
    rgba[..., :3] *= rgba[..., 3:]  # premultiplied
    return rgba


# -- EXR -----------------------------------------------------------------------------


def test_exr_color_roundtrip_half(tmp_path):
    path = tmp_path / "shot.0101.exr"
    rgba = _gradient()
    write_image(str(path), rgba, kind="color", metadata={})
    spec, pixels = _read(path)
    assert spec.width == 6 and spec.height == 4
    assert tuple(spec.channelnames) == ("R", "G", "B", "A")
    assert spec.format == oiio.TypeDesc("half")
    assert spec.alpha_channel == 3
    assert spec.get_string_attribute("compression") == "zip"
    # half keeps ~3 decimal digits
    np.testing.assert_allclose(pixels, rgba, rtol=1e-3, atol=1e-4)
    # premultiplied alpha preserved as given (no division on write/read)
    assert pixels[0, -1, 0] == pytest.approx(1.0, rel=1e-3)  # 2.0 * 0.5
    assert pixels[0, 0, 3] == pytest.approx(0.5)
    chroma = _attrs(spec)["chromaticities"].value
    assert chroma == pytest.approx((0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290), abs=1e-6)
    assert _leftovers(tmp_path) == []


def test_rows_written_top_first(tmp_path):
    path = tmp_path / "rows.exr"
    rgba = np.zeros((3, 2, 4), np.float32)
    rgba[0, :, 0] = 1.0  # top row red
    rgba[2, :, 2] = 1.0  # bottom row blue
    rgba[..., 3] = 1.0
    write_image(str(path), rgba, kind="color", metadata={})
    _, pixels = _read(path)
    assert pixels[0, 0, 0] == 1.0 and pixels[0, 0, 2] == 0.0
    assert pixels[2, 0, 2] == 1.0 and pixels[2, 0, 0] == 0.0


def test_exr_float_pixel_type(tmp_path):
    path = tmp_path / "f.exr"
    rgba = np.full((2, 2, 4), 0.1234567, np.float32)
    write_image(str(path), rgba, kind="color", metadata={}, pixel_type="float")
    spec, pixels = _read(path)
    assert spec.format == oiio.TypeDesc("float")
    assert pixels[0, 0, 0] == np.float32(0.1234567)


def test_exr_depth_is_float_z(tmp_path):
    path = tmp_path / "shot.0101.depth.exr"
    depth = np.array([[1.0, 123456.789], [1e-3, 70000.0]], np.float32)[..., np.newaxis]
    write_image(str(path), depth, kind="data", metadata={}, channel_names=aov_channel_names("depth", 1))
    spec, pixels = _read(path)
    assert tuple(spec.channelnames) == ("Z",)
    assert spec.format == oiio.TypeDesc("float")
    assert spec.z_channel == 0
    assert pixels[0, 1, 0] == np.float32(123456.789)  # beyond half range, exact
    assert pixels[1, 1, 0] == 70000.0


def test_exr_normal_and_primid(tmp_path):
    normal = np.zeros((2, 2, 3), np.float32)
    normal[..., 2] = -1.0
    normal[0, 0] = [0.6, 0.0, 0.8]
    write_image(str(tmp_path / "n.exr"), normal, kind="data", metadata={},
                channel_names=aov_channel_names("normal", 3))
    spec, pixels = _read(tmp_path / "n.exr")
    assert tuple(spec.channelnames) == ("R", "G", "B")
    np.testing.assert_array_equal(pixels, normal)

    ids = np.array([[-1, 0], [7, 16_000_000]], np.float32)[..., np.newaxis]
    write_image(str(tmp_path / "id.exr"), ids, kind="data", metadata={},
                channel_names=aov_channel_names("primId", 1))
    spec, pixels = _read(tmp_path / "id.exr")
    assert tuple(spec.channelnames) == ("primId",)
    np.testing.assert_array_equal(pixels[..., 0], [[-1, 0], [7, 16_000_000]])


def test_exr_metadata(tmp_path):
    path = tmp_path / "meta.exr"
    world_to_camera = Gf.Matrix4d(1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, -1.5, 2.0, -10.0, 1)
    world_to_ndc = np.arange(16, dtype=np.float64).reshape(4, 4) / 8.0
    write_image(
        str(path),
        _gradient(),
        kind="color",
        metadata={
            "worldToCamera": world_to_camera,
            "worldToNDC": world_to_ndc,
            "frame": 101.5,
            "camera": "/World/cam",
            "renderer": "hdfx 0.1.0",
            "hdfx:samples": 16,
            "hdfx:exposure": 0.5,
            "hdfx:motionBlur": True,
            "hdfx:ignored": None,
        },
    )
    spec, _ = _read(path)
    attrs = _attrs(spec)
    assert attrs["worldToCamera"].type == oiio.TypeDesc("matrix")
    assert attrs["worldToCamera"].value == pytest.approx(
        (1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, -1.5, 2.0, -10.0, 1))
    assert attrs["worldToNDC"].type == oiio.TypeDesc("matrix")
    assert attrs["worldToNDC"].value == pytest.approx(tuple(world_to_ndc.reshape(16)))
    assert attrs["hdfx:frame"].value == pytest.approx(101.5)
    assert spec.get_string_attribute("hdfx:camera") == "/World/cam"
    assert spec.get_string_attribute("hdfx:renderer") == "hdfx 0.1.0"
    assert spec.get_int_attribute("hdfx:samples") == 16
    assert spec.get_float_attribute("hdfx:exposure") == pytest.approx(0.5)
    assert spec.get_int_attribute("hdfx:motionBlur") == 1
    assert "hdfx:ignored" not in attrs


def test_bad_metadata_type(tmp_path):
    with pytest.raises(TypeError):
        write_image(str(tmp_path / "m.exr"), _gradient(), kind="color", metadata={"x": object()})
    with pytest.raises(TypeError):
        write_image(str(tmp_path / "m.exr"), _gradient(), kind="color", metadata={"worldToNDC": [1, 2, 3]})
    assert os.listdir(tmp_path) == []


# -- PNG / TIFF / JPEG ---------------------------------------------------------------


def test_quantise_rounds_half_up():
    values = np.array([0.0, 0.5, 1.0, 0.2, 1.5, -0.1, np.nan], np.float32)
    assert quantise(values).tolist() == [0, 128, 255, 51, 255, 0, 0]
    assert quantise(np.array([0.5]), "uint16").tolist() == [32768]


def test_png_8bit_quantisation_and_straight_alpha(tmp_path):
    path = tmp_path / "shot.0001.png"
    display = np.array([[[0.5, 0.2, 1.0, 0.5], [0.0, 1.0, 0.25, 1.0]]], np.float32)
    write_image(str(path), display, kind="color", metadata={"frame": 1, "camera": "/cam"})
    spec, pixels = _read(path, unassociated=True, fmt="uint8")
    assert spec.format == oiio.TypeDesc("uint8")
    assert tuple(spec.channelnames) == ("R", "G", "B", "A")
    # stored as given (straight alpha), not divided or multiplied by alpha
    assert pixels[0, 0].tolist() == [128, 51, 255, 128]
    assert pixels[0, 1].tolist() == [0, 255, 64, 255]
    # PNG keeps text: numbers are written as text there
    assert spec.get_string_attribute("hdfx:camera") == "/cam"
    assert spec.get_string_attribute("hdfx:frame") == "1"


def test_png_16bit(tmp_path):
    path = tmp_path / "deep.png"
    display = np.array([[[0.5, 0.25, 1.0, 1.0]]], np.float32)
    write_image(str(path), display, kind="color", metadata={}, pixel_type="uint16")
    spec, pixels = _read(path, unassociated=True, fmt="uint16")
    assert spec.format == oiio.TypeDesc("uint16")
    assert pixels[0, 0].tolist() == [32768, 16384, 65535, 65535]


def test_tiff_16bit_unassociated(tmp_path):
    path = tmp_path / "t.tif"
    display = np.array([[[0.5, 0.5, 0.5, 0.5]]], np.float32)
    write_image(str(path), display, kind="color", metadata={"camera": "/cam"}, pixel_type="uint16")
    spec, pixels = _read(path, unassociated=True, fmt="uint16")
    assert spec.format == oiio.TypeDesc("uint16")
    assert spec.get_int_attribute("oiio:UnassociatedAlpha") == 1
    assert pixels[0, 0].tolist() == [32768] * 4
    assert spec.get_string_attribute("ImageDescription") == "hdfx:camera=/cam"


def test_jpeg_drops_alpha_and_is_readable(tmp_path):
    path = tmp_path / "shot.jpg"
    display = np.zeros((8, 8, 4), np.float32)
    display[..., 0] = 0.5
    display[..., 1] = 0.25
    display[..., 3] = 0.3
    write_image(str(path), display, kind="color", metadata={"frame": 3, "renderer": "hdfx"})
    spec, pixels = _read(path, fmt="uint8")
    assert spec.get_string_attribute("ImageDescription") == "hdfx:frame=3; hdfx:renderer=hdfx"
    assert spec.get_string_attribute("Software") == "hdfx"
    assert spec.nchannels == 3
    assert tuple(spec.channelnames) == ("R", "G", "B")
    assert abs(int(pixels[4, 4, 0]) - 128) <= 3
    assert abs(int(pixels[4, 4, 1]) - 64) <= 3
    assert int(pixels[4, 4, 2]) <= 3


def test_pixel_type_not_available(tmp_path):
    with pytest.raises(OutputError, match="uint16"):
        write_image(str(tmp_path / "a.jpg"), np.zeros((2, 2, 3), np.float32), kind="color",
                    metadata={}, pixel_type="uint16")
    with pytest.raises(OutputError):
        write_image(str(tmp_path / "a.exr"), np.zeros((2, 2, 3), np.float32), kind="color",
                    metadata={}, pixel_type="uint8")
    assert os.listdir(tmp_path) == []


# -- atomic writing and errors -------------------------------------------------------


def test_temp_name():
    assert temp_path_for("out/shot.0101.exr") == f"out/.shot.0101.tmp-{os.getpid()}.exr"


def test_overwrite_and_no_temp_left(tmp_path):
    path = tmp_path / "x.exr"
    write_image(str(path), np.zeros((2, 2, 4), np.float32), kind="color", metadata={})
    write_image(str(path), np.ones((2, 2, 4), np.float32), kind="color", metadata={})
    _, pixels = _read(path)
    assert pixels.min() == 1.0
    assert sorted(os.listdir(tmp_path)) == ["x.exr"]


def test_creates_missing_folders(tmp_path):
    path = tmp_path / "a" / "b" / "c.png"
    write_image(str(path), np.zeros((1, 1, 3), np.float32), kind="color", metadata={})
    assert path.is_file()


def test_unsupported_extension(tmp_path):
    path = tmp_path / "shot.xyz"
    with pytest.raises(OutputError) as info:
        write_image(str(path), np.zeros((2, 2, 4), np.float32), kind="color", metadata={})
    assert str(path) in str(info.value)
    assert "\n" not in str(info.value)
    assert os.listdir(tmp_path) == []


def test_failure_after_temp_written_removes_it(tmp_path):
    # The destination is a folder: the temporary image is written, the final
    # rename fails, and the temporary file must be gone.
    target = tmp_path / "shot.exr"
    target.mkdir()
    (target / "keep").write_text("x")
    with pytest.raises(OutputError) as info:
        write_image(str(target), np.zeros((2, 2, 4), np.float32), kind="color", metadata={})
    assert str(target) in str(info.value)
    assert _leftovers(tmp_path) == []
    assert sorted(os.listdir(tmp_path)) == ["shot.exr"]


def test_too_many_channels_for_png(tmp_path):
    path = tmp_path / "five.png"
    with pytest.raises(OutputError) as info:
        write_image(str(path), np.zeros((2, 2, 5), np.float32), kind="color", metadata={})
    assert str(path) in str(info.value)
    assert os.listdir(tmp_path) == []


def test_occupied_temporary_name_is_left_alone(tmp_path):
    # Something that is not ours occupies the temporary name (another PID namespace's
    # writer with our PID, or a folder): the write claims the next free name, succeeds,
    # and the occupant is left alone.
    path = tmp_path / "shot.exr"
    os.mkdir(temp_path_for(str(path)))
    write_image(str(path), np.full((2, 2, 4), 0.5, np.float32), kind="color", metadata={})
    _, pixels = _read(path)
    assert pixels.shape == (2, 2, 4) and np.all(pixels == 0.5)
    assert os.path.isdir(temp_path_for(str(path)))
    assert sorted(os.listdir(tmp_path)) == sorted([os.path.basename(temp_path_for(str(path))),
                                                   "shot.exr"])


def test_unwritable_folder(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    path = blocker / "sub" / "shot.exr"
    with pytest.raises(OutputError) as info:
        write_image(str(path), np.zeros((2, 2, 4), np.float32), kind="color", metadata={})
    assert str(info.value).startswith(f"cannot write {path}:")
    with pytest.raises(OutputError) as info:
        check_output_writable(str(path))
    assert str(info.value).startswith(f"cannot write {path}:")
    assert sorted(os.listdir(tmp_path)) == ["file"]


def test_check_output_writable(tmp_path):
    path = tmp_path / "new" / "shot.0001.exr"
    check_output_writable(str(path))
    assert (tmp_path / "new").is_dir()
    assert os.listdir(tmp_path / "new") == []
    with pytest.raises(OutputError, match="unsupported"):
        check_output_writable(str(tmp_path / "shot.xyz"))
    (tmp_path / "dir.exr").mkdir()
    with pytest.raises(OutputError, match="folder"):
        check_output_writable(str(tmp_path / "dir.exr"))
