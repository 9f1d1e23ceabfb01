"""What a UsdRender settings prim asks of a render, and the session layer hdfx opens with.

usdrecord's order for the settings prim: ``--renderSettingsPrimPath``, else the
``renderSource`` of ``--renderPassPrimPath``, else the stage's ``renderSettingsPrimPath``
metadata (both flags together are an error). The settings give the camera, resolution and
conform policy; its RenderProduct prims (``products``) name the files of a frame
(``productName``, a ``#`` run is the frame number) and their RenderVar prims
(``orderedVars``) the AOVs each file holds, by ``sourceName`` (the var's own name when none
is authored) mapped to hdfx's AOVs ``color depth normal primId``. A var hdfx cannot produce
is warned about once, naming its prim, and left out.

The session layer: an anonymous layer whose sublayers are ``--override`` files (the last
given strongest) over ``--sessionLayer``; ``--variant PRIM:SET=SEL`` selections are
authored in it, so they win over everything in the stage.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from hdfx.errors import HdfxError
from pxr import Sdf, Usd, UsdRender

#: RenderVar sourceName -> hdfx AOV (Hydra's AOV tokens and common renderer names).
SOURCE_NAMES = {
    "color": "color", "ci": "color", "c": "color", "rgba": "color", "rgb": "color",
    "beauty": "color",
    "depth": "depth", "z": "depth",
    "normal": "normal", "n": "normal",
    "primid": "primId", "id": "primId",
}


@dataclass
class RenderVar:
    path: str
    source: str             # the sourceName (or the prim's name)
    aov: str | None         # the hdfx AOV, None when hdfx has none


@dataclass
class RenderProduct:
    path: str
    name: str               # productName, as authored
    aovs: list[str]         # hdfx AOVs in orderedVars order, unknown ones left out
    resolution: tuple[int, int] | None = None
    camera: str | None = None


@dataclass
class SettingsPrim:
    path: str
    source: str             # which flag or metadata named it
    camera: str | None
    resolution: tuple[int, int] | None
    conform_policy: str | None
    pixel_aspect: float | None
    products: list[RenderProduct] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def parse_variant(spec: str) -> tuple[str, str, str]:
    """``/World/Vase:shape=round`` -> (prim path, variant set, selection)."""
    prim, sep, rest = spec.partition(":")
    vset, eq, sel = rest.partition("=")
    if not sep or not eq or not prim or not vset.strip() or not sel.strip():
        raise HdfxError(f"--variant {spec!r}: expected PRIM:SET=SELECTION, e.g. "
                        f"/World/Vase:shape=round")
    if not prim.startswith("/") or not Sdf.Path.IsValidPathString(prim):
        raise HdfxError(f"--variant {spec!r}: {prim!r} is not an absolute prim path")
    return prim, vset.strip(), sel.strip()


def session_layer(session_path: str | None, overrides: list[str] | None,
                  variants: list[str] | None) -> Sdf.Layer | None:
    """The layer the stage opens with as its session layer; None when nothing asks for one
    (usd-core then makes its own anonymous layer)."""
    import os

    overrides = list(overrides or [])
    variants = [parse_variant(v) for v in (variants or [])]
    if not session_path and not overrides and not variants:
        return None
    layer = Sdf.Layer.CreateAnonymous("hdfx-session.usda")
    for flag, path in [("--override", p) for p in reversed(overrides)] + \
            ([("--sessionLayer", session_path)] if session_path else []):
        if not os.path.isfile(path):
            raise HdfxError(f"{flag}: layer not found: {path}")
        try:
            opened = Sdf.Layer.FindOrOpen(path)
        except Exception as exc:     # Tf.ErrorException: a parse error
            from hdfx.usd.stage import tf_message

            raise HdfxError(f"{flag}: cannot open {path}: {tf_message(exc)}") from None
        if opened is None:
            raise HdfxError(f"{flag}: cannot open {path}: not a USD layer usd-core can read")
        layer.subLayerPaths.append(os.path.abspath(path))
    for prim, vset, sel in variants:
        spec = Sdf.CreatePrimInLayer(layer, Sdf.Path(prim))
        spec.specifier = Sdf.SpecifierOver
        spec.variantSelections[vset] = sel
    return layer


def check_variants(stage: Usd.Stage, variants: list[str] | None) -> None:
    """Each ``--variant`` names a prim, variant set and selection the stage has."""
    for spec in variants or []:
        path, vset, sel = parse_variant(spec)
        prim = stage.GetPrimAtPath(path)
        if not prim or not prim.IsDefined():
            raise HdfxError(f"--variant {spec}: no prim {path} on the stage (or outside "
                            f"--mask)")
        sets = prim.GetVariantSets()
        if not sets.HasVariantSet(vset):
            have = ", ".join(sets.GetNames()) or "none"
            raise HdfxError(f"--variant {spec}: prim {path} has no variant set {vset!r} "
                            f"(its sets: {have})")
        names = sets.GetVariantSet(vset).GetVariantNames()
        if sel not in names:
            raise HdfxError(f"--variant {spec}: variant set {vset!r} of {path} has no "
                            f"variant {sel!r} (its variants: {', '.join(names)})")


def settings_prim_path(stage: Usd.Stage, settings: str | None,
                       render_pass: str | None) -> tuple[str | None, str]:
    """The settings prim to use and what named it, in usdrecord's order."""
    if settings and render_pass:
        raise HdfxError("cannot give both --renderSettingsPrimPath and --renderPassPrimPath")
    if settings:
        return settings, "--renderSettingsPrimPath"
    if render_pass:
        prim = stage.GetPrimAtPath(render_pass) if Sdf.Path.IsValidPathString(
            render_pass) else None
        if not prim or not prim.IsA(UsdRender.Pass):
            raise HdfxError(f"--renderPassPrimPath: {render_pass} is not a UsdRender Pass "
                            f"prim")
        targets = UsdRender.Pass(prim).GetRenderSourceRel().GetForwardedTargets()
        if not targets:
            raise HdfxError(f"--renderPassPrimPath: {render_pass} has no renderSource")
        return targets[0].pathString, f"the renderSource of {render_pass}"
    meta = stage.GetMetadata("renderSettingsPrimPath") if stage.HasAuthoredMetadata(
        "renderSettingsPrimPath") else None
    if meta:
        return str(meta), "the stage's renderSettingsPrimPath metadata"
    return None, ""


def read_settings(stage: Usd.Stage, path: str, source: str) -> SettingsPrim | None:
    """The settings prim at ``path``; None when it is not a UsdRender Settings prim."""
    if not Sdf.Path.IsValidPathString(path) or not path.startswith("/"):
        return None
    prim = stage.GetPrimAtPath(path)
    if not prim or not prim.IsA(UsdRender.Settings):
        return None
    s = UsdRender.Settings(prim)
    res = s.GetResolutionAttr().Get()     # the schema's fallback (1920x1080) counts here
    out = SettingsPrim(path=path, source=source, camera=_camera(s),
                       resolution=(int(res[0]), int(res[1])) if res is not None else None,
                       conform_policy=_get(s.GetAspectRatioConformPolicyAttr()),
                       pixel_aspect=_get(s.GetPixelAspectRatioAttr()))
    warned: set[str] = set()
    for target in s.GetProductsRel().GetForwardedTargets():
        pprim = stage.GetPrimAtPath(target)
        if not pprim or not pprim.IsA(UsdRender.Product):
            out.warnings.append(f"render settings {path}: product {target} is not a "
                                f"RenderProduct prim; left out")
            continue
        product = UsdRender.Product(pprim)
        name = product.GetProductNameAttr().Get()
        name = str(name) if name else pprim.GetName()
        aovs: list[str] = []
        for vpath in product.GetOrderedVarsRel().GetForwardedTargets():
            var = _read_var(stage, vpath)
            if var is None:
                out.warnings.append(f"render product {target}: {vpath} is not a RenderVar "
                                    f"prim; left out")
            elif var.aov is None:
                if var.path not in warned:
                    warned.add(var.path)
                    out.warnings.append(
                        f"render var {var.path}: sourceName {var.source!r} is not an AOV "
                        f"hdfx renders (color, depth, normal, primId); left out")
            elif var.aov not in aovs:
                aovs.append(var.aov)
        if not aovs:
            if product.GetOrderedVarsRel().GetForwardedTargets():
                out.warnings.append(f"render product {target}: none of its vars is an AOV "
                                    f"hdfx renders; no file written for it")
                continue
            aovs = ["color"]           # a product without vars: the beauty image
        out.products.append(RenderProduct(path=target.pathString, name=name, aovs=aovs,
                                          resolution=_res(product), camera=_camera(product)))
    return out


def _read_var(stage: Usd.Stage, path) -> RenderVar | None:
    prim = stage.GetPrimAtPath(path)
    if not prim or not prim.IsA(UsdRender.Var):
        return None
    source = UsdRender.Var(prim).GetSourceNameAttr().Get() or prim.GetName()
    return RenderVar(path=path.pathString, source=str(source),
                     aov=SOURCE_NAMES.get(str(source).lower()))


def _camera(schema) -> str | None:
    cams = schema.GetCameraRel().GetForwardedTargets()
    return cams[0].pathString if cams else None


def _res(schema) -> tuple[int, int] | None:
    attr = schema.GetResolutionAttr()
    if not attr.HasAuthoredValue():
        return None
    res = attr.Get()
    return (int(res[0]), int(res[1])) if res is not None else None


def _get(attr):
    return attr.Get() if attr.HasAuthoredValue() else None
