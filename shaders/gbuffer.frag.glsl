// The G-buffer pass of the deferred path: the opaque and cut-out UsdPreviewSurface items write
// their material inputs after textures and primvar readers (material_inputs.glsl, the same
// evaluation as the forward effect) into the G-buffer (gbuffer_layout.glsl), under the
// frame's MSAA; cut-outs keep alpha-to-coverage (as a sample mask, below). The colour target gets the emitted part
// (composite_radiance with no light: it does not depend on the lights); the lighting pass
// (deferred_lighting.frag.glsl) adds the lit part once per pixel. The data AOVs are written
// exactly as the forward effect writes them.
#include "frame_constants.glsl"
#include "safe_math.glsl"
#include "instance_flags.glsl"
#include "material.glsl"
#include "surface_io.glsl"
#include "material_inputs.glsl"
#include "gbuffer_layout.glsl"

flat in uint v_light_mask;

layout(location = GB_P) out uvec4 o_gb_p;
layout(location = GB_A) out uvec4 o_gb_a;
layout(location = GB_B) out uvec4 o_gb_b;

void main() {
    bool front = gl_FrontFacing;
    vec3 to_camera = u_exposure.y > 0.5 ? -u_view_dir.xyz : u_camera_pos.xyz - v_world_pos;
    vec3 v = safe_normalize(to_camera, vec3(0.0, 0.0, 1.0));
    vec3 ng = safe_normalize(v_normal, v);
    if (!front) ng = -ng;

    MaterialInputs mi = material_inputs(v, ng, front);

    o_gb_p = uvec4(floatBitsToUint(v_world_pos), v_light_mask);
    float code = mi.presence ? mi.opacity : -1.0 - mi.opacity;
    vec3 spec = mi.specular_workflow ? clamp(mi.specular_color, 0.0, 1.0)
                                     : vec3(mi.metallic, -1.0, 0.0);
    o_gb_a = uvec4(packHalf2x16(mi.diffuse_color.rg), packHalf2x16(vec2(mi.diffuse_color.b, code)),
                   packHalf2x16(spec.rg), packHalf2x16(vec2(spec.b, mi.roughness)));
    o_gb_b = uvec4(packHalf2x16(vec2(mi.clearcoat, mi.clearcoat_roughness)),
                   packHalf2x16(vec2(mi.ior, mi.occlusion)),
                   packSnorm2x16(oct_encode(mi.n)), packSnorm2x16(oct_encode(ng)));

    // surface_shading.glsl composite_radiance without light: the emitted part, both modes.
    vec3 emitted = mi.emissive * mi.opacity;
    vec4 result = vec4(emitted * u_exposure.x, mi.opacity);
#ifdef ALPHA_TO_COVERAGE
    // Alpha-to-coverage done here as a sample mask rather than by GL: GL's alpha-to-one
    // would also overwrite the .w word of every G-buffer target (llvmpipe treats integer
    // targets alike), and without it the colour's alpha would be the coverage instead of 1
    // per kept sample. Sample s is kept where coverage > s / N, as llvmpipe's own
    // alpha-to-coverage does (lp_bld_alpha), so the edges match the forward path's.
    int keep = int(clamp(ceil(mi.coverage * float(gl_NumSamples)), 0.0,
                         float(gl_NumSamples)));
    gl_SampleMask[0] = int((1u << uint(keep)) - 1u);
#endif
    o_color = clamp_to_half(result);
    write_aovs(mi.n);
}
