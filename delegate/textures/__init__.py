"""Texture loading for hdfx, CPU side: UsdUVTexture asset paths to float pixel arrays.

:mod:`hdfx.textures.loader` resolves ``inputs:file`` through the USD asset resolver
(``<UDIM>`` tiles and ``.usdz`` members included), decodes with OpenImageIO, applies the
sRGB decode, flips rows to USD's lower-left origin and sanitises NaN/Inf.  Nothing in this
package touches OpenGL (the resource registry uploads) or reads USD scene data.
"""

from __future__ import annotations

from .loader import (
    UDIM_TILES,
    UDIM_TOKEN,
    TextureError,
    TextureImage,
    TextureRequest,
    load,
    resolve,
    srgb_to_linear,
    texture_cache_dir,
)

__all__ = [
    "UDIM_TILES",
    "UDIM_TOKEN",
    "TextureError",
    "TextureImage",
    "TextureRequest",
    "load",
    "resolve",
    "srgb_to_linear",
    "texture_cache_dir",
]
