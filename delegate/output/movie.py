"""``--movie OUT.mp4|OUT.mov`` and ``--contactSheet OUT.png``: a range's frames, once written.

Both read the display-referred colour files back from disk, in the range's order, after the
last frame is written - so a resumed (``--skip-existing``) or farm-rendered range gives the
same movie as a single run: the same files in the same order through the same encoder
settings. EXR colour files pass through the run's display transform first
(``--colorCorrectionMode``); alpha is composited over black.

Movies: H.264 (libx264, yuv420p, CRF 16, preset medium, one thread) in .mp4, or ProRes 422 HQ
(prores_ks, yuv422p10le) in .mov, tagged BT.709 primaries/matrix with the sRGB transfer, at
the stage's ``framesPerSecond`` unless ``--fps`` says otherwise. Odd image sides are padded
by one repeated row/column (4:2:0 and 4:2:2 need even sides). One encoder thread keeps the
bits independent of the machine's core count.
"""
from __future__ import annotations

import math
import os
import time
from fractions import Fraction

import numpy as np
from hdfx.errors import HdfxError, OutputError

CODECS = {"h264": ("libx264", "yuv420p"), "prores": ("prores_ks", "yuv422p10le")}
H264_OPTIONS = {"crf": "16", "preset": "medium"}
PRORES_OPTIONS = {"profile": "3", "vendor": "apl0"}       # 422 HQ


def check_movie_args(args) -> None:
    """Bad --movie/--contactSheet/--fps flags, before any rendering."""
    if args.movie:
        ext = os.path.splitext(args.movie)[1].lower()
        if ext not in (".mp4", ".mov"):
            raise HdfxError(f"--movie {args.movie}: the name must end in .mp4 or .mov")
        if args.movieCodec == "prores" and ext == ".mp4":
            raise HdfxError("--movieCodec prores needs a .mov movie")
        if "#" in args.movie:
            raise HdfxError(f"--movie {args.movie}: one movie holds the range; no # in its "
                            f"name")
    if args.fps is not None and not (math.isfinite(args.fps) and args.fps > 0):
        raise HdfxError(f"--fps must be a positive number, got {args.fps}")
    if args.contactSheet:
        ext = os.path.splitext(args.contactSheet)[1].lower()
        if ext not in (".png", ".jpg", ".jpeg", ".tif", ".tiff"):
            raise HdfxError(f"--contactSheet {args.contactSheet}: PNG, JPEG or TIFF")
    if args.thumbWidth < 16:
        raise HdfxError(f"--thumbWidth must be >= 16, got {args.thumbWidth}")


def display_frame(path: str, color=None) -> np.ndarray:
    """The colour file at ``path`` as (H, W, 3) uint8 display values over black."""
    import OpenImageIO as oiio

    if not os.path.exists(path):
        raise OutputError(f"frame {path} is missing: render it before making a movie")
    buf = oiio.ImageBuf(path)
    if buf.has_error:
        raise OutputError(f"cannot read {path}: {buf.geterror()}")
    nch = buf.spec().nchannels
    if path.lower().endswith(".exr"):
        px = buf.get_pixels(oiio.FLOAT)
        if nch < 4:
            px = np.concatenate([px[..., :3], np.ones(px.shape[:2] + (1,), np.float32)], -1)
        disp = color.apply(px) if color is not None else np.clip(px, 0, 1)
        rgb = np.clip(disp[..., :3], 0.0, 1.0)
        a = np.clip(disp[..., 3:4], 0.0, 1.0) if disp.shape[-1] > 3 else 1.0
        return np.round(rgb * a * 255.0).astype(np.uint8)
    px = buf.get_pixels(oiio.UINT8)
    if nch == 1:
        px = np.repeat(px, 3, axis=-1)
    rgb = px[..., :3].astype(np.uint16)
    if nch >= 4:                            # straight alpha over black, exact integers
        a = px[..., 3:4].astype(np.uint16)
        rgb = (rgb * a + 127) // 255
    return rgb.astype(np.uint8)


def _even(rgb: np.ndarray) -> np.ndarray:
    h, w = rgb.shape[:2]
    if h % 2 or w % 2:
        rgb = np.pad(rgb, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
    return rgb


def encode_movie(paths: list[str], out: str, fps: float, codec: str | None = None,
                 color=None) -> dict:
    """Encode the colour files ``paths`` in order into ``out`` (written atomically)."""
    import av

    ext = os.path.splitext(out)[1].lower()
    codec = codec or ("prores" if ext == ".mov" else "h264")
    name, pix_fmt = CODECS[codec]
    rate = Fraction(fps).limit_denominator(1001)
    folder = os.path.dirname(os.path.abspath(out))
    os.makedirs(folder, exist_ok=True)
    tmp = os.path.join(folder, f".{os.path.basename(out)}.tmp-{os.getpid()}{ext}")
    t0 = time.perf_counter()
    read_ms = 0.0
    try:
        with av.open(tmp, mode="w", format="mp4" if ext == ".mp4" else "mov") as container:
            stream = container.add_stream(name, rate=rate)
            stream.pix_fmt = pix_fmt
            stream.options = dict(H264_OPTIONS if codec == "h264" else PRORES_OPTIONS)
            stream.codec_context.thread_count = 1
            for attr, value in (("colorspace", 1), ("color_primaries", 1),
                                ("color_trc", 13), ("color_range", 1)):
                try:
                    setattr(stream.codec_context, attr, value)
                except (AttributeError, TypeError, ValueError):
                    pass
            size = None
            for k, path in enumerate(paths):
                tr = time.perf_counter()
                rgb = _even(display_frame(path, color))
                read_ms += (time.perf_counter() - tr) * 1e3
                if size is None:
                    size = rgb.shape[:2]
                    stream.height, stream.width = size
                elif rgb.shape[:2] != size:
                    raise OutputError(f"frame {path} is {rgb.shape[1]}x{rgb.shape[0]}, the "
                                      f"movie's first frame {size[1]}x{size[0]}")
                frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
                frame = frame.reformat(format=pix_fmt, dst_colorspace="ITU709",
                                       src_colorspace="ITU709")
                frame.pts = k
                for packet in stream.encode(frame):
                    container.mux(packet)
            for packet in stream.encode():
                container.mux(packet)
        os.replace(tmp, out)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    total = (time.perf_counter() - t0) * 1e3
    return {"path": out, "codec": name, "pix_fmt": pix_fmt, "fps": float(rate),
            "frames": len(paths), "ms": round(total, 1),
            "ms_per_frame": round(total / max(1, len(paths)), 2),
            "encode_ms_per_frame": round((total - read_ms) / max(1, len(paths)), 2)}


def decode_movie(path: str) -> list[np.ndarray]:
    """Every frame of a movie as (H, W, 3) uint8 RGB (tests, checks)."""
    import av

    with av.open(path) as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]


def contact_sheet(paths: list[str], labels: list[str], out: str, thumb_width: int = 192,
                  color=None) -> dict:
    """Thumbnails of ``paths`` in rows, each labelled below with its frame number."""
    from hdfx.output.writers import write_image
    from PIL import Image, ImageDraw, ImageFont

    thumbs = []
    for path in paths:
        rgb = display_frame(path, color)
        h, w = rgb.shape[:2]
        tw = min(thumb_width, w)
        th = max(1, round(h * tw / w))
        thumbs.append(np.asarray(Image.fromarray(rgb).resize((tw, th), Image.BOX)))
    tw = max(t.shape[1] for t in thumbs)
    th = max(t.shape[0] for t in thumbs)
    cols = max(1, math.ceil(math.sqrt(len(thumbs))))
    rows = math.ceil(len(thumbs) / cols)
    label_h, gap = 16, 4
    cell_w, cell_h = tw + gap, th + label_h + gap
    sheet = Image.new("RGB", (cols * cell_w + gap, rows * cell_h + gap), (24, 24, 24))
    draw = ImageDraw.Draw(sheet)
    font = ImageFont.load_default()
    for k, (thumb, label) in enumerate(zip(thumbs, labels)):
        x = gap + (k % cols) * cell_w
        y = gap + (k // cols) * cell_h
        sheet.paste(Image.fromarray(thumb), (x, y))
        draw.text((x + 2, y + th + 2), label, fill=(230, 230, 230), font=font)
    pixels = np.asarray(sheet, dtype=np.float32) / 255.0
    write_image(out, pixels, kind="color")
    return {"path": out, "frames": len(thumbs), "columns": cols, "rows": rows,
            "thumb": [tw, th]}


def _label(t) -> str:
    if t is None:
        return "default"
    return f"{t:g}" if float(t) != int(t) else str(int(t))


def write_outputs(args, plan, log) -> dict:
    """The movie and contact sheet a render asked for; their stats entries."""
    paths = [plan.color_file(i) for i in range(len(plan.times))]
    color = plan.color
    stats = {}
    if args.movie:
        fps = args.fps or plan.stage.GetFramesPerSecond() or 24.0
        stats["movie"] = encode_movie(paths, args.movie, fps, args.movieCodec, color)
        m = stats["movie"]
        log.info(f"movie {args.movie}: {m['frames']} frame(s), {m['codec']} at {m['fps']:g} "
                 f"fps, {m['ms_per_frame']:.1f} ms/frame", event="movie", **m)
    if args.contactSheet:
        stats["contact_sheet"] = contact_sheet(paths, [_label(t) for t in plan.times],
                                               args.contactSheet, args.thumbWidth, color)
        log.info(f"contact sheet {args.contactSheet}: {len(paths)} frame(s)",
                 event="contact_sheet")
    return stats
