"""UsdLux lights as emitters the Monte Carlo integrator samples and intersects.

Built from the synced Light prims (``Light.state``: type, world matrix, authored inputs); the
units are those of ``hdfx.passes.lighting`` / ``hdfx.materials.lights`` (README "Lights"):
radiance ``L = intensity 2^exposure color blackbody`` in nits, ``normalize`` divides by the
world-space area (by the distant light's size factor), invisible lights emit nothing.

Each emitter answers, for shading points ``p`` (N,3) with normals ``n``:

* ``sample(p, n, u)`` -> (direction, distance, radiance, pdf): one direction towards the light
  drawn with the uniforms ``u`` (N,2), the distance a shadow ray may travel, the radiance
  arriving along it and its solid-angle density; a delta light (point, angle-0 distant) has
  ``delta = True`` and returns the normal irradiance in ``radiance`` with pdf 1;
* ``intersect(p, dirs)`` -> (t, radiance, pdf): where a BRDF-sampled ray meets the emitter
  (t = inf: never; the dome at t = 1e30), what it carries and the density ``sample`` would
  have given that direction (for the MIS weights).

Sampling: sphere lights by the solid angle of the visible cap (exact for a sphere), rect /
disk / cylinder lights uniformly by area (pdf converted to solid angle), distant lights
uniformly over their cone of directions, the dome by cosine-weighted hemisphere (uniform) or
by the environment's luminance (textured). Shaping (cone, softness, focus, focusTint) is
evaluated for the direction from the light's origin to the shading point, as the GL effect;
so is an IES profile (``shaping:ies:file``, on sphere, rect, disk and cylinder lights): for
an area light the profile is not integrated over the emitter but looked up once, from its
centre (the approximation of Karma's and RenderMan's previews), and scales every point of it.
Single-sided emitters (rect, disk) emit along their -Z only; spheres and cylinders outwards.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hdfx.materials.brdf import orthonormal_basis, safe_normalize
from hdfx.materials.sampling import cosine_hemisphere

FAR = 1e30


def _f(params: dict, name: str, default):
    v = params.get(name)
    return default if v is None else v


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / max(float(np.linalg.norm(v)), 1e-30)


@dataclass
class Emitter:
    path: str
    kind: str                       # distant | sphere | point | rect | disk | cylinder | dome
    radiance: np.ndarray            # (3,) L (normalize applied); for delta lights see above
    delta: bool = False
    diffuse: float = 1.0
    specular: float = 1.0
    shadow: bool = True
    shadow_color: np.ndarray = field(default_factory=lambda: np.zeros(3))
    shadow_distance: float = -1.0
    shadow_falloff: float = -1.0
    shadow_gamma: float = 1.0
    centre: np.ndarray = field(default_factory=lambda: np.zeros(3))
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))  # emission
    u: np.ndarray = field(default_factory=lambda: np.zeros(3))    # half extents / radii
    v: np.ndarray = field(default_factory=lambda: np.zeros(3))
    radius: float = 0.0
    cos_max: float = 1.0            # distant: cos of the half angle
    area: float = 0.0
    shaping: tuple | None = None    # (cos_outer, cos_inner, focus, tint (3,))
    environment: object = None      # textured dome: hdfx.materials.environment.Environment
    ies: tuple | None = None        # (IESProfile, light_to_world, angleScale, normalize)
    texture: np.ndarray | None = None   # rect light texture:file, (H,W,4) linear, row 0 t=0

    # ------------------------------------------------------------------ shaping
    def _shape(self, p: np.ndarray) -> np.ndarray:
        out = self._cone(p)
        if self.ies is not None:      # the full-resolution profile (GL: a resampled table)
            from hdfx.materials.lights import ies_factor

            profile, m, scale, normalize = self.ies
            out = out * ies_factor(profile, m, p, scale, normalize)[:, None]
        return out

    def _texel(self, q: np.ndarray) -> np.ndarray:
        """Rect light texture at points q on the light (bilinear, clamped), (N,3)."""
        if self.texture is None:
            return np.ones((len(q), 3))
        from hdfx.materials.lights import rect_texture_st
        from hdfx.reference.surface import sample_bilinear

        st = rect_texture_st(self.centre, self.u, self.v, q)
        return sample_bilinear(self.texture, st[:, 0], st[:, 1], "clamp", "clamp")[:, :3]

    def _cone(self, p: np.ndarray) -> np.ndarray:
        if self.shaping is None:
            return np.ones((len(p), 1))
        c_out, c_in, focus, tint = self.shaping
        d, _ = safe_normalize(p - self.centre, self.axis)
        c = d @ self.axis
        if c_in > c_out + 1e-6:
            x = np.clip((c - c_out) / (c_in - c_out), 0.0, 1.0)
            cone = x * x * (3.0 - 2.0 * x)
        else:
            cone = (c >= c_out).astype(float)
        out = np.repeat(cone[:, None], 3, 1)
        if focus > 0.0:
            k = np.maximum(c, 0.0) ** focus
            out = out * (tint[None] + (1.0 - tint[None]) * k[:, None])
        return out

    # ------------------------------------------------------------------ sampling
    def sample(self, p: np.ndarray, n: np.ndarray, u: np.ndarray):
        k = self.kind
        m = len(p)
        if k == "point":
            w = self.centre - p
            d = np.linalg.norm(w, axis=-1)
            wi, _ = safe_normalize(w, n)
            e = self.radiance[None] / np.maximum(d, max(self.radius, 1e-4))[:, None] ** 2
            return wi, d, e * self._shape(p), np.ones(m)
        if k == "distant":
            if self.delta:
                return (np.broadcast_to(-self.axis, (m, 3)).copy(), np.full(m, FAR),
                        np.broadcast_to(self.radiance, (m, 3)).copy(), np.ones(m))
            wi = _cone_sample(-self.axis, self.cos_max, u)
            pdf = 1.0 / (2.0 * np.pi * (1.0 - self.cos_max))
            return wi, np.full(m, FAR), np.broadcast_to(self.radiance, (m, 3)).copy(), \
                np.full(m, pdf)
        if k == "sphere":
            w = self.centre - p
            d = np.linalg.norm(w, axis=-1)
            inside = d <= self.radius
            lc, _ = safe_normalize(w, n)
            s = np.clip(self.radius / np.maximum(d, 1e-300), 0.0, 1.0)
            cos_max = np.sqrt(np.maximum(1.0 - s * s, 0.0))
            wi = _cone_sample_each(lc, cos_max, u)
            pdf = 1.0 / (2.0 * np.pi * np.maximum(1.0 - cos_max, 1e-12))
            # Distance to the sphere along wi (the near root).
            b = np.sum(wi * w, -1)
            disc = np.maximum(b * b - (d * d - self.radius ** 2), 0.0)
            t = b - np.sqrt(disc)
            # Inside (the GL/numpy models' limit: pi L from the hemisphere): cosine sampling.
            wc = _cosine_sample(n, u)
            wi = np.where(inside[:, None], wc, wi)
            pdf = np.where(inside, np.maximum(np.sum(wc * n, -1), 1e-12) / np.pi, pdf)
            t = np.where(inside, 0.0, np.maximum(t, 0.0))
            rad = np.broadcast_to(self.radiance, (m, 3)) * self._shape(p)
            return wi, t, rad, pdf
        if k in ("rect", "disk", "cylinder"):
            q, nq = self._area_point(u, m)
            w = q - p
            d2 = np.sum(w * w, -1)
            d = np.sqrt(d2)
            wi, _ = safe_normalize(w, n)
            cos_l = -np.sum(wi * nq, -1)
            if k == "cylinder":
                cos_l = np.abs(cos_l) * (cos_l > 0)
            ok = (cos_l > 1e-9) & (d > 0)
            pdf = np.where(ok, d2 / (self.area * np.maximum(cos_l, 1e-9)), 0.0)
            rad = np.where(ok[:, None], self.radiance[None] * self._shape(p) * self._texel(q),
                           0.0)
            return wi, d, rad, pdf
        if k == "dome":
            if self.environment is not None:
                wi, pdf = self.environment.sample(u[:, 0], u[:, 1])
                rad = self.radiance[None] * self.environment.radiance(wi)
                return wi, np.full(m, FAR), rad, pdf
            wi = _cosine_sample(n, u)
            pdf = np.maximum(np.sum(wi * n, -1), 1e-12) / np.pi
            return wi, np.full(m, FAR), np.broadcast_to(self.radiance, (m, 3)).copy(), pdf
        raise AssertionError(k)

    def _area_point(self, u: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
        if self.kind == "rect":
            q = (self.centre + (2 * u[:, :1] - 1) * self.u + (2 * u[:, 1:2] - 1) * self.v)
            return q, np.broadcast_to(self.axis, (m, 3))
        if self.kind == "disk":
            r = np.sqrt(u[:, :1])
            phi = 2 * np.pi * u[:, 1:2]
            q = self.centre + r * np.cos(phi) * self.u + r * np.sin(phi) * self.v
            return q, np.broadcast_to(self.axis, (m, 3))
        # cylinder: side only, axis along self.u (half axis), radius self.radius.
        a = _unit(self.u)
        e1, e2 = orthonormal_basis(a[None])
        phi = 2 * np.pi * u[:, 1:2]
        nq = np.cos(phi) * e1 + np.sin(phi) * e2
        q = self.centre + (2 * u[:, :1] - 1) * self.u + self.radius * nq
        return q, nq

    # ------------------------------------------------------------------ intersection
    def intersect(self, p: np.ndarray, dirs: np.ndarray):
        """(t, radiance, pdf) of BRDF-sampled rays meeting this emitter (t = inf: miss)."""
        m = len(p)
        k = self.kind
        t = np.full(m, np.inf)
        rad = np.zeros((m, 3))
        pdf = np.zeros(m)
        if self.delta or k == "point":
            return t, rad, pdf
        if k == "distant":
            hit = (dirs @ -self.axis) >= self.cos_max
            t[hit] = FAR
            rad[hit] = self.radiance
            pdf[hit] = 1.0 / (2.0 * np.pi * (1.0 - self.cos_max))
            return t, rad, pdf
        if k == "dome":
            t[:] = FAR
            if self.environment is not None:
                rad = self.radiance[None] * self.environment.radiance(dirs)
                pdf = self.environment.pdf(dirs)
            else:
                rad[:] = self.radiance
                pdf[:] = -1.0          # the caller uses the cosine pdf at its own normal
            return t, rad, pdf
        if k == "sphere":
            w = self.centre - p
            b = np.sum(dirs * w, -1)
            c = np.sum(w * w, -1) - self.radius ** 2
            disc = b * b - c
            # A point inside the sphere meets it in every direction, at distance 0; its
            # light samples are cosine-distributed (sample()), pdf -1 tells the caller so.
            inside = c <= 0
            hit = ((disc >= 0) & (b > 0) & (c > 0)) | inside
            th = np.where(inside, 0.0, b - np.sqrt(np.maximum(disc, 0.0)))
            t = np.where(hit, th, np.inf)
            d = np.sqrt(np.maximum(np.sum(w * w, -1), 1e-300))
            s = np.clip(self.radius / d, 0.0, 1.0)
            cos_max = np.sqrt(np.maximum(1.0 - s * s, 0.0))
            pdf = np.where(hit, 1.0 / (2.0 * np.pi * np.maximum(1.0 - cos_max, 1e-12)), 0.0)
            pdf = np.where(inside, -1.0, pdf)
            rad = np.where(hit[:, None], self.radiance[None] * self._shape(p), 0.0)
            return t, rad, pdf
        if k in ("rect", "disk"):
            denom = dirs @ self.axis
            front = denom < -1e-12
            th = np.where(front, ((self.centre - p) @ self.axis) / np.where(front, denom, -1.0),
                          np.inf)
            q = p + dirs * np.where(np.isfinite(th), th, 0.0)[:, None]
            rel = q - self.centre
            a = rel @ self.u / max(self.u @ self.u, 1e-300)
            b = rel @ self.v / max(self.v @ self.v, 1e-300)
            inside = (np.abs(a) <= 1) & (np.abs(b) <= 1) if k == "rect" else (a * a + b * b
                                                                              <= 1)
            hit = front & (th > 0) & inside
            t = np.where(hit, th, np.inf)
            cos_l = np.maximum(-denom, 1e-9)
            pdf = np.where(hit, th * th / (self.area * cos_l), 0.0)
            rad = np.where(hit[:, None], self.radiance[None] * self._shape(p) * self._texel(q),
                           0.0)
            return t, rad, pdf
        if k == "cylinder":
            a = _unit(self.u)
            half = float(np.linalg.norm(self.u))
            w = p - self.centre
            dp = dirs - np.outer(dirs @ a, a)
            wp = w - np.outer(w @ a, a)
            qa = np.sum(dp * dp, -1)
            qb = 2 * np.sum(dp * wp, -1)
            qc = np.sum(wp * wp, -1) - self.radius ** 2
            disc = qb * qb - 4 * qa * qc
            ok = (disc >= 0) & (qa > 1e-18) & (qc > 0)
            th = (-qb - np.sqrt(np.maximum(disc, 0))) / np.where(qa > 0, 2 * qa, 1.0)
            along = (w + dirs * th[:, None]) @ a
            hit = ok & (th > 0) & (np.abs(along) <= half)
            t = np.where(hit, th, np.inf)
            q = p + dirs * np.where(hit, th, 0.0)[:, None]
            nq, _ = safe_normalize((q - self.centre) - np.outer((q - self.centre) @ a, a), dirs)
            cos_l = np.maximum(-np.sum(dirs * nq, -1), 1e-9)
            pdf = np.where(hit, th * th / (self.area * cos_l), 0.0)
            rad = np.where(hit[:, None], self.radiance[None] * self._shape(p), 0.0)
            return t, rad, pdf
        raise AssertionError(k)


def _cone_sample(axis: np.ndarray, cos_max: float, u: np.ndarray) -> np.ndarray:
    return _cone_sample_each(np.broadcast_to(axis, (len(u), 3)), np.full(len(u), cos_max), u)


def _cone_sample_each(axis: np.ndarray, cos_max: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Uniform directions in the cones (axis, cos_max), one per row."""
    t, b = orthonormal_basis(axis)
    c = 1.0 - u[:, 0] * (1.0 - cos_max)
    s = np.sqrt(np.maximum(1.0 - c * c, 0.0))
    phi = 2.0 * np.pi * u[:, 1]
    return (s * np.cos(phi))[:, None] * t + (s * np.sin(phi))[:, None] * b + c[:, None] * axis


def _cosine_sample(n: np.ndarray, u: np.ndarray) -> np.ndarray:
    return cosine_hemisphere(n, u[:, 0], u[:, 1])


def _ies(p: dict, m: np.ndarray, path: str, warn) -> tuple | None:
    value = p.get("inputs:shaping:ies:file")
    file = getattr(value, "resolvedPath", "") or getattr(value, "path", "") if value else ""
    if not file:
        return None
    from hdfx.materials import ies as ies_files

    try:
        profile = ies_files.load(file)
    except ies_files.IESError as exc:
        if warn is not None:
            warn(f"{path}: IES profile {exc}; the reference lights without it")
        return None
    return (profile, np.asarray(m, float), float(_f(p, "inputs:shaping:ies:angleScale", 0.0)),
            bool(_f(p, "inputs:shaping:ies:normalize", False)))


def build_emitters(lights, camera_view: np.ndarray | None, headlight: bool,
                   environment_of=None, warn=None, texture_of=None) -> list[Emitter]:
    """Emitters of the visible Light prims (the GL path's conventions), each made by its
    kind's module (delegate/lights/, through the registry); the camera headlight
    (a distant light of irradiance pi from the camera) when none is supported.
    ``texture_of(light)`` gives a rect light's texture:file pixels (or None)."""
    from hdfx.lights.common import light_radiance
    from hdfx.lights.registry import kind_of

    out: list[Emitter] = []
    lit = False                     # a supported light is present, even one emitting nothing
    for light in lights:
        st = light.state
        if st is None or not st.visible:
            continue
        p, m = st.params, st.transform
        L = light_radiance(p)
        norm = bool(_f(p, "inputs:normalize", False))
        common = dict(
            path=light.path, diffuse=float(_f(p, "inputs:diffuse", 1.0)),
            specular=float(_f(p, "inputs:specular", 1.0)),
            shadow=bool(_f(p, "inputs:shadow:enable", True)),
            shadow_color=np.array(_f(p, "inputs:shadow:color", (0.0, 0.0, 0.0)), float),
            shadow_distance=float(_f(p, "inputs:shadow:distance", -1.0)),
            shadow_falloff=float(_f(p, "inputs:shadow:falloff", -1.0)),
            shadow_gamma=float(_f(p, "inputs:shadow:falloffGamma", 1.0)),
            centre=np.array(m[:3, 3], float), axis=-_unit(m[:3, 2]))
        kind = kind_of(light.type_name)
        if kind is None:
            if warn is not None:
                warn(f"{light.path} ({light.type_name}): the reference renderer does not emit "
                     f"this light type")
            continue
        lit = True                  # a zero-area light is still a light: no headlight (GL rule)
        out.extend(kind.emitter(light, L, norm, common, warn=warn, texture_of=texture_of,
                                environment_of=environment_of))
    if not out and not lit and headlight and camera_view is not None:
        cam_to_world = np.linalg.inv(camera_view)
        toward = _unit(cam_to_world[:3, 2])
        out.append(Emitter(path="<headlight>", kind="distant", radiance=np.full(3, np.pi),
                           delta=True, shadow=False, axis=-toward))
    return out


def _shaping(p: dict, axis: np.ndarray) -> tuple | None:
    cone = min(max(float(_f(p, "inputs:shaping:cone:angle", 180.0)), 0.0), 180.0)
    softness = min(max(float(_f(p, "inputs:shaping:cone:softness", 0.0)), 0.0), 1.0)
    focus = max(float(_f(p, "inputs:shaping:focus", 0.0)), 0.0)
    tint = np.array(_f(p, "inputs:shaping:focusTint", (0.0, 0.0, 0.0)), float)
    if cone >= 180.0 and focus <= 0.0:
        return None
    return (math.cos(math.radians(cone)), math.cos(math.radians(cone * (1.0 - softness))),
            focus, tint)
