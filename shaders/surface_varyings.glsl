// What mesh.vert.glsl hands every fragment program over: position, normals, colour, st,
// tangent, ids and the generic primvar streams the shader key uses (PV<k>). Included by
// surface_io.glsl (the surface programs) and depth_only.frag.glsl (cut-out casters), which
// reads only what material_opacity() needs of it.
in vec3 v_world_pos;
in vec3 v_normal;
in vec4 v_color;
in vec2 v_st;
in vec4 v_tangent;
flat in uint v_prim_id;
flat in uint v_flags;
flat in uint v_material;
// Generic primvar streams the shader key uses (PV<k>), face-varying like the rest.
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
