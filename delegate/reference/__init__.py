"""The CPU reference renderer: an unbiased Monte Carlo renderer of exactly the scene model the
GL path draws, used to measure every GL approximation against the converged answer.

It consumes the same synced render-index prims as the GL passes (draw items, materials,
lights, cameras; nothing reads USD a second time) and the numpy BRDF, sampling and light
models of ``hdfx.materials``; rays are traced by Embree through ``embreex``.

    scene.py       draw items -> world triangles + one Embree scene (instances flattened)
    surface.py     material networks evaluated at hit points (textures: full resolution,
                   bilinear), shading normals, opacity classes
    emitters.py    UsdLux lights as samplable emitters (solid-angle pdfs, ray intersection
                   for MIS), dome included
    integrator.py  the renderer: camera rays, next-event estimation + BRDF sampling with
                   multiple importance sampling, cut-outs, transparency, light and shadow
                   linking, optional extra bounces; tiles on two threads, seeded
    metrics.py     FLIP / relative MSE / noise floor of a GL image against the reference
"""
