// The single-pass UsdPreviewSurface effect: the material inputs (material_inputs.glsl: a
// constant, a texture, a primvar stream or a display primvar per input), all of the scene's
// lights evaluated in this one pass (surface_shading.glsl, the lighting library the deferred
// pass shares), and the AOVs.
// Features whose inputs are constants that disable them are compiled out by the key:
// HAS_CLEARCOAT, HAS_EMISSIVE, HAS_NORMAL_MAP, OPACITY_MASKED, OPACITY_TRANSLUCENT.
// With shading_path "deferred" the opaque and cut-out items use gbuffer.frag.glsl instead;
// translucent items, OIT (oit_surface.frag.glsl wraps this file) and --shading unlit stay here.
#include "frame_constants.glsl"
#include "safe_math.glsl"
#include "instance_flags.glsl"
#include "material.glsl"
#include "preview_brdf.glsl"
#include "lights.glsl"
#include "surface_lighting.glsl"

#include "surface_io.glsl"
#include "material_inputs.glsl"
#include "surface_shading.glsl"

void main() {
#ifdef TRANSLUCENT_PASS
    bool front = gl_FrontFacing != ((v_flags & FLAG_MIRRORED) != 0u);
    if (!front && (v_flags & FLAG_SINGLE_SIDED) != 0u) discard;
#else
    bool front = gl_FrontFacing;
#endif
    vec3 to_camera = u_exposure.y > 0.5 ? -u_view_dir.xyz : u_camera_pos.xyz - v_world_pos;
    vec3 v = safe_normalize(to_camera, vec3(0.0, 0.0, 1.0));
    vec3 ng = safe_normalize(v_normal, v);
    if (!front) ng = -ng;

    MaterialInputs mi = material_inputs(v, ng, front);

#ifdef SHADING_UNLIT
    // --shading unlit: the surface colour as authored, no lights (geometry checks, previews).
    vec3 diffuse_part = max(mi.diffuse_color, vec3(0.0)), specular_part = vec3(0.0);
    vec3 emissive = vec3(0.0);
#else
    vec3 diffuse_part, specular_part;
    shade_surface(mi, v_world_pos, ng, v, diffuse_part, specular_part);
    vec3 emissive = mi.emissive;
#endif
    vec3 radiance = composite_radiance(diffuse_part, specular_part, emissive, mi.opacity,
                                       mi.presence);
    vec4 result = vec4(radiance * u_exposure.x, mi.opacity);
#ifdef OPACITY_MASKED
    result.a = mi.coverage;  // read by alpha-to-coverage; alpha-to-one stores 1 per sample
#endif
    o_color = clamp_to_half(result);
    write_aovs(mi.n);
}
