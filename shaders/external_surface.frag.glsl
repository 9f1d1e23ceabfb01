// The host of an external effect file (the 2004 paper's .fx files, for USD): a material whose
// surface is a sourceAsset shader naming a .glsl file. That file is included below as
// "hdfx_user_effect.glsl" and must define
//
//     vec4 hdfx_effect(EffectInput e);     // premultiplied radiance + alpha, before exposure
//
// Its parameters are declared in comment lines the host parses (materials/effect.py,
// parse_effect_parameters; effect_parameters(path) lists them for a GUI):
//     // @param float bands = 4 range(1, 16): number of tone bands
//     // @param texture pattern = (1, 1, 1, 1): a colour map (the value is its fallback)
// It runs inside hdfx's single pass like the emulated standard material and may use:
//   hdfx_param(PARAM_<name>)   its shader's inputs:<name> as vec4 (scalars in .x), from the
//                              material's parameter block (a value change never recompiles);
//                              a declared parameter not authored has its declared default
//   hdfx_texture(TEXTURE_<name>, st)   a texture parameter (its asset input, or the
//                              UsdUVTexture connected to it) sampled at st: mip-mapped,
//                              fallback when the file fails, scale/bias of a UsdUVTexture
//   hdfx_irradiance(p, n)      the summed irradiance of every light of the scene at p (rgb)
//   hdfx_shade_preview(...)    UsdPreviewSurface shading of all lights for given inputs
//   e.position, e.normal, e.view, e.st, e.display_color, e.front
#include "frame_constants.glsl"
#include "safe_math.glsl"
#include "instance_flags.glsl"
#include "material.glsl"
#include "preview_brdf.glsl"
#include "lights.glsl"
#include "surface_lighting.glsl"

#include "surface_io.glsl"

// EffectParams (binding 2) and MAX_EFFECT_PARAMS: material_block.glsl (materials/layout.py).
HDFX_DECLARE_EFFECT_PARAMS
#define hdfx_param(i) effect_params[v_material * uint(MAX_EFFECT_PARAMS) + uint(i)]
#define hdfx_texture(SLOT, ST) sample_slot(HDFX_CAT(u_tex, SLOT), materials[v_material].tex[SLOT], ST)

struct EffectInput {
    vec3 position;
    vec3 normal;
    vec3 view;
    vec2 st;
    vec4 display_color;
    bool front;
};

// Irradiance of all lights with a white Lambertian receiver: E = pi * (outgoing radiance).
vec3 hdfx_irradiance(vec3 p, vec3 n) {
    Surface white = make_surface(vec3(1.0), true, vec3(0.0), 0.0, 1.0, 0.0, 0.0, 1.5);
    vec3 d, s;
    shade_lights(white, p, n, n, d, s, n);
    return d * PI;
}

vec3 hdfx_shade_preview(vec3 p, vec3 n, vec3 v, vec3 diffuse_color, float roughness,
                        float metallic) {
    Surface surf = make_surface(diffuse_color, false, vec3(0.0), metallic, roughness, 0.0,
                                0.0, 1.5);
    vec3 d, s;
    shade_lights(surf, p, n, v, d, s, n);
    return d + s;
}

#include "hdfx_user_effect.glsl"

void main() {
#ifdef TRANSLUCENT_PASS
    bool front = gl_FrontFacing != ((v_flags & FLAG_MIRRORED) != 0u);
    if (!front && (v_flags & FLAG_SINGLE_SIDED) != 0u) discard;
#else
    bool front = gl_FrontFacing;
#endif
    EffectInput e;
    vec3 to_camera = u_exposure.y > 0.5 ? -u_view_dir.xyz : u_camera_pos.xyz - v_world_pos;
    e.view = safe_normalize(to_camera, vec3(0.0, 0.0, 1.0));
    e.normal = safe_normalize(v_normal, e.view);
    if (!front) e.normal = -e.normal;
    e.position = v_world_pos;
    e.st = v_st;
    e.display_color = v_color;
    e.front = front;
    vec4 c = hdfx_effect(e);
    c = mix(c, vec4(0.0), isnan(c));
    o_color = clamp_to_half(vec4(c.rgb * u_exposure.x, clamp(c.a, 0.0, 1.0)));
    write_aovs(e.normal);
}
