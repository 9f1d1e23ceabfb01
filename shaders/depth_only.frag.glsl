// The depth pre-pass: no colour, so the shading pass runs each pixel's effect once
// (llvmpipe shades every fragment that passes the depth test, so overdraw is paid in full).
// With OPACITY_MASKED (a cut-out caster in the shadow pass, passes/shadow_pass.py): the
// material's opacity evaluated from the same inputs as preview_surface.frag.glsl - the
// constant, a texture slot (its UsdTransform2d and st set), a primvar stream or
// displayOpacity (the key's OPACITY_SRC / _TEX / _PV / _CH defines) - and the fragment
// discarded below opacityThreshold, so the map holds the cut-out. Without it the program
// is exactly the plain depth-only one.
#ifdef OPACITY_MASKED
#include "material.glsl"

in vec4 v_color;
in vec2 v_st;
flat in uint v_material;
#ifdef PV0
in vec4 v_pv0;
#endif
#ifdef PV1
in vec4 v_pv1;
#endif
#ifdef PV2
in vec4 v_pv2;
#endif
#ifdef PV3
in vec4 v_pv3;
#endif
#ifndef OPACITY_SRC
#define OPACITY_SRC SRC_CONST
#endif

void main() {
#if OPACITY_SRC == SRC_TEX
    float opacity = pick1(TEX(OPACITY_TEX), OPACITY_CH);
#elif OPACITY_SRC == SRC_PRIMVAR
    float opacity = pick1(HDFX_PV(OPACITY_PV), OPACITY_CH);
#elif OPACITY_SRC == SRC_OPACITY
    float opacity = v_color.a;
#else
    float opacity = materials[v_material].diffuse_opacity.a;
#endif
    opacity = clamp(isnan(opacity) ? 1.0 : opacity, 0.0, 1.0);
    if (opacity < materials[v_material].params1.y) discard;
}
#else
void main() {}
#endif
