"""Output side of hdfx: frame lists, output file names, image writers, display transforms.

* :mod:`.frames` — USD FrameSpec parsing (``--frames 101:109x2,120``);
* :mod:`.paths` — the ``#`` frame placeholder and AOV file names;
* :mod:`.writers` — atomic image writing through OpenImageIO;
* :mod:`.color` — sRGB / OpenColorIO display transforms for PNG, JPEG, TIFF.

This package does not render, open stages or parse the command line.
"""

from .color import DEFAULT_OCIO_CONFIG, MODES, ColorCorrection, srgb_encode
from .frames import frame_digits, parse_frame_spec
from .paths import COLOR_AOV, OutputPattern, aov_path
from .writers import (
    SUPPORTED_EXTENSIONS,
    aov_channel_names,
    check_output_writable,
    default_channel_names,
    quantise,
    write_image,
)

__all__ = [
    "COLOR_AOV",
    "DEFAULT_OCIO_CONFIG",
    "MODES",
    "SUPPORTED_EXTENSIONS",
    "ColorCorrection",
    "OutputPattern",
    "aov_channel_names",
    "aov_path",
    "check_output_writable",
    "default_channel_names",
    "frame_digits",
    "parse_frame_spec",
    "quantise",
    "srgb_encode",
    "write_image",
]
