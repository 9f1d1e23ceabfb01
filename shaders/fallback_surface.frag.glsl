// The fallback surface: displayColor/displayOpacity, Lambert under a camera headlight
// (usdview's shading when a stage has no lights and no materials are read). Writes the
// colour (premultiplied by opacity) and, when enabled, the data AOVs.
#include "frame_constants.glsl"
#include "safe_math.glsl"
#include "instance_flags.glsl"

in vec3 v_world_pos;
in vec3 v_normal;
in vec4 v_color;
in vec2 v_st;
flat in uint v_prim_id;
flat in uint v_flags;

layout(location = 0) out vec4 o_color;
#ifdef AOV_DEPTH
layout(location = AOV_DEPTH) out float o_depth;
#endif
#ifdef AOV_NORMAL
layout(location = AOV_NORMAL) out vec4 o_normal;
#endif
#ifdef AOV_PRIMID
layout(location = AOV_PRIMID) out uint o_prim_id;
#endif


void main() {
#ifdef TRANSLUCENT_PASS
    // Translucent draws are one sorted multi-draw with counter-clockwise fronts and no face
    // culling: undo mirroring and cull single-sided back faces here.
    bool front = gl_FrontFacing != ((v_flags & FLAG_MIRRORED) != 0u);
    if (!front && (v_flags & FLAG_SINGLE_SIDED) != 0u) discard;
#else
    // Opaque groups set glFrontFace per winding, so gl_FrontFacing is already true-front.
    bool front = gl_FrontFacing;
#endif
    vec3 to_camera = u_exposure.y > 0.5 ? -u_view_dir.xyz : u_camera_pos.xyz - v_world_pos;
    vec3 v = safe_normalize(to_camera, vec3(0.0, 0.0, 1.0));
    vec3 n = safe_normalize(v_normal, v);
    if (!front) n = -n;
    // Headlight irradiance pi: a surface facing the camera shows its albedo.
    float n_dot_l = max(dot(n, v), 0.0);
    vec3 radiance = clamp(v_color.rgb, 0.0, 1.0) * n_dot_l * u_exposure.x;
    float alpha = clamp(v_color.a, 0.0, 1.0);
    o_color = clamp_to_half(vec4(radiance * alpha, alpha));
#ifdef AOV_DEPTH
    o_depth = length(u_camera_pos.xyz - v_world_pos);
#endif
#ifdef AOV_NORMAL
    o_normal = vec4(n, 1.0);
#endif
#ifdef AOV_PRIMID
    o_prim_id = v_prim_id;
#endif
}
