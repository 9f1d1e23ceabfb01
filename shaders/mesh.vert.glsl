// The vertex stage of every surface program: face-vertex attributes, one instance row each.
#include "frame_constants.glsl"
#include "instances.glsl"

layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec4 a_color;
layout(location = 3) in vec2 a_st;
layout(location = 4) in uint a_slot;     // index into `instances`, per instance (divisor 1)
layout(location = 5) in vec4 a_tangent;  // xyz tangent, w handedness (0: none)
// Generic primvar streams (PV<k> in the shader key): values as authored, object space.
#ifdef PV0
layout(location = 6) in vec4 a_pv0;
out vec4 v_pv0;
#endif
#ifdef PV1
layout(location = 7) in vec4 a_pv1;
out vec4 v_pv1;
#endif
#ifdef PV2
layout(location = 8) in vec4 a_pv2;
out vec4 v_pv2;
#endif
#ifdef PV3
layout(location = 9) in vec4 a_pv3;
out vec4 v_pv3;
#endif

out vec3 v_world_pos;
out vec3 v_normal;
out vec4 v_color;
out vec2 v_st;
flat out uint v_prim_id;
flat out uint v_flags;
flat out uint v_material;
flat out uint v_light_mask;
out vec4 v_tangent;

void main() {
    Instance inst = instances[a_slot];
    vec4 world = inst.model * vec4(a_position, 1.0);
    v_world_pos = world.xyz;
    v_normal = mat3(inst.normal_matrix) * a_normal;
    v_color = a_color;
    v_st = a_st;
    v_prim_id = inst.ids.x;
    v_flags = inst.ids.y;
    v_material = inst.ids.z;
    v_light_mask = inst.ids.w;
    v_tangent = vec4(mat3(inst.model) * a_tangent.xyz, a_tangent.w);
#ifdef PV0
    v_pv0 = a_pv0;
#endif
#ifdef PV1
    v_pv1 = a_pv1;
#endif
#ifdef PV2
    v_pv2 = a_pv2;
#endif
#ifdef PV3
    v_pv3 = a_pv3;
#endif
    gl_Position = u_view_proj * world;
}
