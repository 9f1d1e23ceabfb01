// The depth pre-pass: no colour, so the shading pass runs each pixel's effect once
// (llvmpipe shades every fragment that passes the depth test, so overdraw is paid in full).
// With OPACITY_MASKED (a cut-out caster in the shadow pass, passes/shadow_pass.py): the
// material's opacity from the same evaluation as the surface programs
// (material_inputs.glsl material_opacity: the constant, a texture slot with its
// UsdTransform2d and st set, a primvar stream or displayOpacity) and the fragment discarded
// below opacityThreshold, so the map holds the cut-out. Without it the program is exactly
// the plain depth-only one.
#ifdef OPACITY_MASKED
#include "material.glsl"

#include "surface_varyings.glsl"
#define MATERIAL_OPACITY_ONLY
#include "material_inputs.glsl"

void main() {
    if (material_opacity() < materials[v_material].params1.y) discard;
}
#else
void main() {}
#endif
