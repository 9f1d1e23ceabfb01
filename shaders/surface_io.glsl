// The interface every surface program shares: what mesh.vert.glsl hands over, and the
// colour plus the AOV outputs (their locations are the shader key's AOV_* defines).
#include "surface_varyings.glsl"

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

// The data AOVs of a surface: camera distance, world normal, primId.
void write_aovs(vec3 n) {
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
