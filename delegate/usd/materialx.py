"""MaterialX for hdfx: the node ids that are UsdPreviewSurface under another name, the
documented mapping of ``standard_surface`` and ``open_pbr_surface`` to the UsdPreviewSurface
model, and ``.mtlx`` documents read with the ``materialx`` package (the pip usd-core has no
usdMtlx plugin, so a USD reference to a ``.mtlx`` file does not compose).

Mapping (preview input <- MaterialX inputs; a product is folded when one factor is constant):

======================  ================================  ===================================
UsdPreviewSurface       standard_surface                  open_pbr_surface
======================  ================================  ===================================
diffuseColor            base_color x base                 base_color x base_weight
metallic                metalness                         base_metalness
roughness               specular_roughness                specular_roughness
clearcoat               coat                              coat_weight
clearcoatRoughness      coat_roughness                    coat_roughness
emissiveColor           emission_color x emission         emission_color x emission_luminance
opacity                 opacity (mean of the colour)      geometry_opacity
ior                     specular_IOR                      specular_ior
normal                  normal (through ND_normalmap)     geometry_normal (ND_normalmap)
======================  ================================  ===================================

Everything else that is authored away from its default is reported as lost (one warning per
material naming the inputs): transmission, subsurface, sheen/fuzz, thin film, specular
weight/colour, anisotropy, coat colour, diffuse roughness, thin-walled. ``emission_luminance``
is taken as is (nits, the unit of hdfx's emissive radiance).
"""
from __future__ import annotations

import os

#: MaterialX node ids that are the USD preview nodes (usdMtlx's own definitions).
ALIASES = {
    "ND_UsdPreviewSurface_surfaceshader": "UsdPreviewSurface",
    "ND_UsdUVTexture": "UsdUVTexture",
    "ND_UsdUVTexture_23": "UsdUVTexture",
    "ND_UsdTransform2d": "UsdTransform2d",
    "ND_UsdPrimvarReader_float": "UsdPrimvarReader_float",
    "ND_UsdPrimvarReader_vector2": "UsdPrimvarReader_float2",
    "ND_UsdPrimvarReader_vector3": "UsdPrimvarReader_float3",
    "ND_UsdPrimvarReader_vector4": "UsdPrimvarReader_float4",
    "ND_UsdPrimvarReader_integer": "UsdPrimvarReader_int",
}

STANDARD = "ND_standard_surface_surfaceshader"
OPENPBR = "ND_open_pbr_surface_surfaceshader"
PBR_IDS = (STANDARD, OPENPBR)

# preview input -> (colour-ish MaterialX input, its default, weight input or None, default)
PBR_MAP = {
    STANDARD: {
        "diffuseColor": ("base_color", (0.8, 0.8, 0.8), "base", 1.0),
        "metallic": ("metalness", (0.0,), None, None),
        "roughness": ("specular_roughness", (0.2,), None, None),
        "clearcoat": ("coat", (0.0,), None, None),
        "clearcoatRoughness": ("coat_roughness", (0.1,), None, None),
        "emissiveColor": ("emission_color", (1.0, 1.0, 1.0), "emission", 0.0),
        "opacity": ("opacity", (1.0, 1.0, 1.0), None, None),
        "ior": ("specular_IOR", (1.5,), None, None),
        "normal": ("normal", None, None, None),
    },
    OPENPBR: {
        "diffuseColor": ("base_color", (0.8, 0.8, 0.8), "base_weight", 1.0),
        "metallic": ("base_metalness", (0.0,), None, None),
        "roughness": ("specular_roughness", (0.3,), None, None),
        "clearcoat": ("coat_weight", (0.0,), None, None),
        "clearcoatRoughness": ("coat_roughness", (0.0,), None, None),
        "emissiveColor": ("emission_color", (1.0, 1.0, 1.0), "emission_luminance", 0.0),
        "opacity": ("geometry_opacity", (1.0,), None, None),
        "ior": ("specular_ior", (1.5,), None, None),
        "normal": ("geometry_normal", None, None, None),
    },
}

# inputs the mapping loses, with the default that loses nothing
PBR_LOST = {
    STANDARD: {"diffuse_roughness": 0.0, "specular": 1.0, "specular_color": (1.0, 1.0, 1.0),
               "specular_anisotropy": 0.0, "transmission": 0.0, "subsurface": 0.0,
               "sheen": 0.0, "coat_color": (1.0, 1.0, 1.0), "thin_film_thickness": 0.0,
               "thin_walled": False},
    OPENPBR: {"base_diffuse_roughness": 0.0, "specular_weight": 1.0,
              "specular_color": (1.0, 1.0, 1.0), "specular_roughness_anisotropy": 0.0,
              "transmission_weight": 0.0, "subsurface_weight": 0.0, "fuzz_weight": 0.0,
              "coat_color": (1.0, 1.0, 1.0), "thin_film_weight": 0.0,
              "geometry_thin_walled": False},
}

#: MaterialX address modes -> UsdUVTexture wrap modes.
ADDRESS = {"periodic": "repeat", "clamp": "clamp", "constant": "black", "mirror": "mirror"}

#: MaterialX categories of a .mtlx document's shader node -> node ids above.
CATEGORY_IDS = {"standard_surface": STANDARD, "open_pbr_surface": OPENPBR,
                "UsdPreviewSurface": "ND_UsdPreviewSurface_surfaceshader"}


def mtlx_references(prim) -> list[tuple[str, str, str]]:
    """(authored asset path, resolved path, prim path in the document) of every ``.mtlx``
    reference on ``prim`` (they do not compose with the pip usd-core)."""
    from pxr import Sdf

    out = []
    for spec in prim.GetPrimStack():
        ops = spec.referenceList
        for ref in list(ops.prependedItems) + list(ops.appendedItems) + list(
                ops.explicitItems):
            if ref.assetPath.lower().endswith(".mtlx"):
                resolved = Sdf.ComputeAssetPathRelativeToLayer(spec.layer, ref.assetPath)
                out.append((ref.assetPath, resolved, ref.primPath.pathString))
    return out


def virtual_path(prim_path: str, doc_prim_path: str, material: str) -> str:
    """Where usdMtlx would compose document material ``material`` (at
    ``/MaterialX/Materials/<material>`` in the document) under a prim referencing
    ``doc_prim_path`` of the document (empty: its default prim ``/MaterialX``)."""
    inside = f"/MaterialX/Materials/{material}"
    root = doc_prim_path.rstrip("/") or "/MaterialX"
    if inside == root:
        return prim_path
    if inside.startswith(root + "/"):
        return prim_path.rstrip("/") + inside[len(root):]
    return ""


_LIB: list = []


def _library():
    """MaterialX's standard data libraries (node definitions), loaded once; None when the
    package has none to load."""
    if not _LIB:
        import MaterialX as mx

        try:
            lib = mx.createDocument()
            mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(),
                             lib)
            _LIB.append(lib if lib.getNodeDefs() else None)
        except Exception:  # noqa: BLE001 - an install without libraries: no validation
            _LIB.append(None)
    return _LIB[0]


class MtlxDocument:
    """One ``.mtlx`` file read with the ``materialx`` package (cached per path)."""

    _cache: dict[str, MtlxDocument] = {}

    def __init__(self, path: str) -> None:
        import MaterialX as mx

        self.path = path
        self.doc = mx.createDocument()
        mx.readFromXmlFile(self.doc, path)
        self.problem = None
        lib = _library()
        if lib is not None:      # validation needs the node definitions of the stdlib
            check = mx.createDocument()
            check.copyContentFrom(self.doc)
            check.importLibrary(lib)
            ok, message = check.validate()
            if not ok:
                self.problem = message.strip().splitlines()[0] if message else "invalid"

    @classmethod
    def load(cls, path: str) -> MtlxDocument:
        key = f"{os.path.abspath(path)}@{os.stat(path).st_mtime_ns}"   # an edit reloads
        if key not in cls._cache:
            cls._cache[key] = cls(path)
        return cls._cache[key]

    def material(self, prim_path: str):
        """The surfacematerial node named by the reference's prim path (usdMtlx puts them at
        ``/MaterialX/Materials/<name>``), else the document's only material."""
        name = prim_path.rstrip("/").rsplit("/", 1)[-1] if prim_path else ""
        mats = self.doc.getMaterialNodes()
        for m in mats:
            if m.getName() == name:
                return m
        return mats[0] if len(mats) == 1 else None

    @staticmethod
    def surface_shader(material):
        inp = material.getInput("surfaceshader")
        return inp.getConnectedNode() if inp is not None else None

    def file_path(self, inp) -> str:
        """An image node's file input resolved against the document's fileprefix and
        folder."""
        value = inp.getResolvedValueString()
        if not os.path.isabs(value):
            value = os.path.join(os.path.dirname(self.path), value)
        return os.path.normpath(value)
