"""Movies (H.264 .mp4, ProRes .mov, frame rate, odd sizes, EXR frames) and contact sheets,
decoded and measured against the frames they were made from."""
from __future__ import annotations

import json

import numpy as np
import OpenImageIO as oiio
import pytest
from test_farm import CUBE

from hdfx.cli import main

pytest.importorskip("av")


@pytest.fixture
def cube(tmp_path):
    p = tmp_path / "cube.usda"
    p.write_text(CUBE)
    return p


def hdfx(capsys, *args) -> tuple[int, str]:
    rc = main([str(a) for a in args])
    return rc, capsys.readouterr().err


def rgb8(path) -> np.ndarray:
    px = oiio.ImageBuf(str(path)).get_pixels(oiio.UINT8)
    rgb, a = px[..., :3].astype(np.uint16), px[..., 3:4].astype(np.uint16)
    return ((rgb * a + 127) // 255).astype(np.uint8)       # over black, as the movie


def psnr(a, b) -> float:
    mse = ((a.astype(float) - b.astype(float)) ** 2).mean()
    return 10 * np.log10(255 ** 2 / max(mse, 1e-12))


def test_prores_movie_with_odd_size_and_fps_flag(cube, tmp_path, capsys):
    import av

    from hdfx.output.movie import decode_movie

    rc, err = hdfx(capsys, "render", cube, tmp_path / "f.####.png", "-f", "1:5", "-w", "55",
                   "--movie", tmp_path / "m.mov", "--fps", "25", "--stats", tmp_path / "s.json")
    assert rc == 0, err
    with av.open(str(tmp_path / "m.mov")) as c:
        s = c.streams.video[0]
        assert s.codec_context.name == "prores" and s.average_rate == 25
        assert (s.width, s.height) == (56, 42)          # 55x41 padded to even sides
        assert s.format.name == "yuv422p10le"
    frames = decode_movie(str(tmp_path / "m.mov"))
    assert len(frames) == 5
    for k in (0, 4):
        ref = rgb8(tmp_path / f"f.{k + 1:04d}.png")
        assert ref.shape == (41, 55, 3)
        assert psnr(frames[k][:41, :55], ref) > 38            # ProRes HQ: near-lossless
        # the padding repeats the last column and row
        assert psnr(frames[k][:41, 55], frames[k][:41, 54]) > 35
        assert psnr(frames[k][41, :55], frames[k][40, :55]) > 35
    # frame k of the movie is frame k of the range, not another one
    assert psnr(frames[0][:41, :55], rgb8(tmp_path / "f.0005.png")) < psnr(
        frames[0][:41, :55], rgb8(tmp_path / "f.0001.png"))
    stats = json.loads((tmp_path / "s.json").read_text())
    assert stats["movie"]["frames"] == 5 and stats["movie"]["codec"] == "prores_ks"


def test_movie_of_exr_frames_uses_the_display_transform(cube, tmp_path, capsys):
    from hdfx.output.movie import decode_movie

    rc, err = hdfx(capsys, "render", cube, tmp_path / "f.####.exr", "-f", "1:3", "-w", "64",
                   "--movie", tmp_path / "m.mp4")
    assert rc == 0, err
    rc, err = hdfx(capsys, "render", cube, tmp_path / "p.####.png", "-f", "1:3", "-w", "64")
    assert rc == 0, err
    frames = decode_movie(str(tmp_path / "m.mp4"))
    assert len(frames) == 3
    # an sRGB-encoded picture, close to the PNG of the same frame (not linear values)
    assert psnr(frames[1], rgb8(tmp_path / "p.0002.png")) > 30


def test_contact_sheet_tiles_the_range_with_labels(cube, tmp_path, capsys):
    rc, err = hdfx(capsys, "render", cube, tmp_path / "f.####.png", "-f", "1:5", "-w", "96",
                   "--contactSheet", tmp_path / "sheet.png", "--thumbWidth", "48")
    assert rc == 0, err
    sheet = oiio.ImageBuf(str(tmp_path / "sheet.png")).get_pixels(oiio.UINT8)
    # 5 frames -> 3 columns x 2 rows of 48x36 thumbnails, 16 px labels, 4 px gaps
    assert sheet.shape[:2] == (4 + 2 * (36 + 16 + 4), 4 + 3 * (48 + 4))
    for k in range(5):
        x, y = 4 + (k % 3) * 52, 4 + (k // 3) * 56
        tile = sheet[y:y + 36, x:x + 48, :3].astype(float)
        frame = rgb8(tmp_path / f"f.{k + 1:04d}.png").astype(float)
        small = frame.reshape(36, 2, 48, 2, 3).mean(axis=(1, 3))   # 2x2 box average
        assert np.abs(tile - small).mean() < 2.0
        label = sheet[y + 36:y + 52, x:x + 48, :3]
        assert (label.max(axis=-1) > 150).sum() > 5      # light text on the dark strip
    # the sixth cell is empty (background only)
    empty = sheet[4 + 56:4 + 56 + 52, 4 + 2 * 52:4 + 2 * 52 + 48, :3]
    assert empty.max() == empty.min()


def test_movie_flag_errors(cube, tmp_path, capsys):
    for flags, words in ((["--movie", tmp_path / "m.avi"], ".mp4 or .mov"),
                         (["--movie", tmp_path / "m.mp4", "--movieCodec", "prores"],
                          "needs a .mov"),
                         (["--movie", tmp_path / "m.mp4", "--fps", "0"], "--fps"),
                         (["--contactSheet", tmp_path / "c.exr"], "PNG, JPEG or TIFF")):
        rc, err = hdfx(capsys, "render", cube, tmp_path / "f.png", *flags)
        assert rc == 2 and words in err, err
        assert not (tmp_path / "f.png").exists()        # refused before rendering
