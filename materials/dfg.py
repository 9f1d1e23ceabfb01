"""The split-sum table of the UsdPreviewSurface specular lobe under uniform light, computed by
the numpy BRDF itself (so the GL dome lighting and the CPU reference share one definition).

E_spec(n.v, roughness) = F0 * A + F90 * B, where A and B integrate the GGX lobe (D V cos)
weighted by 1 - (1 - v.h)^5 and (1 - v.h)^5: two furnace evaluations of
``brdf.albedo_estimate`` (specular workflow, no diffuse) separate them. The package ships the
default-size table (``dfg_table.npz``, with the hash of the brdf.py it was integrated from), so
a fresh node pays nothing for it; any other size, or a brdf.py that no longer matches the shipped
hash, is integrated once and cached under ``$HDFX_CACHE_DIR/luts`` keyed by that hash and the
size. ``python -m hdfx.materials.dfg`` rewrites the shipped table (tests/test_dfg_table.py fails
until it is rerun after a brdf.py change).

``analytic`` is the alternative to the table that ``RenderSettings.dfg = "analytic"`` puts in
the effect (the accuracy bench's "table lookup vs analytic" knob): Karis's closed-form fit of
the split-sum terms ("Physically Based Shading on Mobile", 2014), fitted to UE4's BRDF rather
than to this one, so its error against ``table`` is a modelling error the bench measures.

Pure numpy; no GL.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
from hdfx.materials import brdf

SIZE = 32


SHIPPED = Path(__file__).with_name("dfg_table.npz")


def brdf_digest() -> str:
    """The hash of the numpy BRDF the table integrates (it defines the table)."""
    return hashlib.sha1(Path(brdf.__file__).read_bytes()).hexdigest()[:12]


def lut_cache_path(name: str, size: int) -> Path:
    """Where a table integrated or fitted from this brdf.py is cached when the shipped copy
    does not match it: ``$HDFX_CACHE_DIR/luts/<name>_<size>_<brdf hash>.npy``."""
    root = os.environ.get("HDFX_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache",
                                                            "hdfx")
    return Path(root) / "luts" / f"{name}_{size}_{brdf_digest()}.npy"


def _cache_path(size: int) -> Path:
    return lut_cache_path("dfg", size)


def cached_lut(path: Path, shape: tuple, compute) -> np.ndarray:
    """The table cached at ``path`` when it has ``shape`` and is finite, else ``compute()``
    written there atomically (a temporary renamed into place)."""
    if path.is_file():
        try:
            t = np.load(path)
            if t.shape == shape and np.isfinite(t).all():
                return t
        except (OSError, ValueError):
            pass
    t = compute()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp-{os.getpid()}.npy")
    np.save(tmp, t)
    os.replace(tmp, path)
    return t


def shipped_lut(path: Path, shape: tuple) -> np.ndarray | None:
    """The table shipped at ``path`` (an .npz of ``table`` and ``digest``), if it was made
    from this brdf.py and has ``shape``: float32, finite."""
    try:
        with np.load(path) as z:
            if str(z["digest"]) != brdf_digest():
                return None
            t = z["table"]
    except (OSError, KeyError, ValueError):
        return None
    if t.shape == shape and t.dtype == np.float32 and np.isfinite(t).all():
        return t
    return None


def shipped(size: int = SIZE) -> np.ndarray | None:
    """The table shipped with the package, if it was integrated from this brdf.py at ``size``."""
    return shipped_lut(SHIPPED, (size, size, 2))


def compute(size: int = SIZE, samples: int = 16) -> np.ndarray:
    """(size, size, 2) float32: [roughness row, n.v column] -> (A, B), at texel centres.
    16x16 quadrature per lobe: 1.4 s here, within 0.0071 of a 64x64 quadrature (47 s); the
    dome tests hold GL to 2% of the numpy furnace at 64x64."""
    mu = (np.arange(size) + 0.5) / size
    rough = (np.arange(size) + 0.5) / size
    nv, rr = np.meshgrid(mu, rough, indexing="xy")          # (size rough, size mu)
    v = np.stack([np.sqrt(np.maximum(1.0 - nv * nv, 0.0)), np.zeros_like(nv), nv], axis=-1)
    n = np.array([0.0, 0.0, 1.0])

    def furnace(s: float) -> np.ndarray:
        p = brdf.SurfaceParams(diffuse_color=(0.0, 0.0, 0.0), use_specular_workflow=1,
                               specular_color=(s, s, s), roughness=rr)
        return brdf.albedo_estimate(p, n, v, samples=samples)[..., 0]

    e1 = furnace(1.0)                 # F0 = F90 = 1: A + B
    e2 = furnace(0.02)                # F0 = 0.02, F90 = clamp(50 * 0.02) = 1: 0.02 A + B
    a = (e1 - e2) / 0.98
    b = e1 - a
    return np.stack([a, b], axis=-1).astype(np.float32)


def table(size: int = SIZE) -> np.ndarray:
    t = shipped(size)
    if t is not None:
        return t
    return cached_lut(_cache_path(size), (size, size, 2), lambda: compute(size))


#: Karis 2014 (EnvBRDFApprox): r = roughness * C0 + C1.
_C0 = np.array([-1.0, -0.0275, -0.572, 0.022])
_C1 = np.array([1.0, 0.0425, 1.04, -0.04])


def analytic(n_dot_v, roughness) -> np.ndarray:
    """(..., 2): (A, B) of Karis's analytic fit, the twin of shaders/lights.glsl dfg_lookup
    under DFG_ANALYTIC (inputs clamped to [0, 1] as there)."""
    mu = np.clip(np.asarray(n_dot_v, np.float64), 0.0, 1.0)
    rough = np.clip(np.asarray(roughness, np.float64), 0.0, 1.0)
    r = rough[..., None] * _C0 + _C1
    a004 = np.minimum(r[..., 0] * r[..., 0], np.exp2(-9.28 * mu)) * r[..., 0] + r[..., 1]
    return np.stack([-1.04 * a004 + r[..., 2], 1.04 * a004 + r[..., 3]], axis=-1)


def write_shipped() -> Path:
    """Integrate the default-size table and store it beside this module with brdf.py's hash."""
    np.savez(SHIPPED, table=compute(SIZE), digest=np.array(brdf_digest()))
    return SHIPPED


if __name__ == "__main__":
    print(f"wrote {write_shipped()} (brdf.py {brdf_digest()})")
