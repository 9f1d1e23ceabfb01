// The lighting pass of the deferred path: once per pixel, a full-screen triangle reads the
// G-buffer (gbuffer_layout.glsl) and evaluates every light, the dome and its occlusion through
// the forward effect's own library (surface_shading.glsl shade_surface, composite_radiance).
// Edges keep their coverage: the loop runs once per distinct surface among the pixel's
// covered samples (samples written by one fragment hold the same position bits), weighting
// each by its sample count, so a pixel inside one surface pays one trip, as does an empty one
// (weighted 0; llvmpipe runs a loop's body at least once). The light loops walk the pixel's
// tile list (LIGHT_TILES, passes/light_tiles.py) where the pass has one. The result, the mean
// of the lit parts over the pixel's samples with alpha 0, is added (blend ONE, ONE) to every
// sample of the colour, which already holds the emitted part and the per-sample coverage;
// the resolve then averages as before.
#define DEFERRED_LIGHTING
#define MATERIAL_INPUTS_STRUCT_ONLY
#include "frame_constants.glsl"
#include "safe_math.glsl"
#include "preview_brdf.glsl"
#include "lights.glsl"
#include "surface_lighting.glsl"
#include "material_inputs.glsl"
#include "surface_shading.glsl"
#include "gbuffer_layout.glsl"

#if SAMPLES > 1
layout(binding = 16) uniform usampler2DMS u_gb_p;
layout(binding = 17) uniform usampler2DMS u_gb_a;
layout(binding = 18) uniform usampler2DMS u_gb_b;
layout(binding = 19) uniform sampler2DMS u_gb_depth;
#define GB_FETCH(t, s) texelFetch(t, px, s)
#else
layout(binding = 16) uniform usampler2D u_gb_p;
layout(binding = 17) uniform usampler2D u_gb_a;
layout(binding = 18) uniform usampler2D u_gb_b;
layout(binding = 19) uniform sampler2D u_gb_depth;
#define GB_FETCH(t, s) texelFetch(t, px, 0)
#endif

layout(location = 0) out vec4 o_color;

// The lit part of the surface held by sample s (gp: its GB_P texel), exposure applied.
vec3 shade_sample(ivec2 px, int s, uvec4 gp) {
    uvec4 ga = GB_FETCH(u_gb_a, s), gb = GB_FETCH(u_gb_b, s);
    vec2 a0 = unpackHalf2x16(ga.x), a1 = unpackHalf2x16(ga.y);
    vec2 a2 = unpackHalf2x16(ga.z), a3 = unpackHalf2x16(ga.w);
    vec2 b0 = unpackHalf2x16(gb.x), b1 = unpackHalf2x16(gb.y);
    MaterialInputs mi;
    mi.diffuse_color = vec3(a0, a1.x);
    mi.presence = a1.y >= 0.0;
    mi.opacity = mi.presence ? a1.y : -1.0 - a1.y;
    mi.specular_workflow = a2.y >= 0.0;
    mi.specular_color = vec3(a2, a3.x);
    mi.metallic = a2.x;
    mi.roughness = a3.y;
    mi.clearcoat = b0.x;
    mi.clearcoat_roughness = b0.y;
    mi.ior = b1.x;
    mi.occlusion = b1.y;
    mi.emissive = vec3(0.0);
    mi.coverage = 1.0;
    mi.n = oct_decode(unpackSnorm2x16(gb.z));
    vec3 ng = oct_decode(unpackSnorm2x16(gb.w));
    v_light_mask = gp.w;

    vec3 p = uintBitsToFloat(gp.xyz);
    vec3 to_camera = u_exposure.y > 0.5 ? -u_view_dir.xyz : u_camera_pos.xyz - p;
    vec3 v = safe_normalize(to_camera, vec3(0.0, 0.0, 1.0));
    vec3 diffuse_part, specular_part;
    shade_surface(mi, p, ng, v, diffuse_part, specular_part);
    vec3 lit = composite_radiance(diffuse_part, specular_part, vec3(0.0), mi.opacity,
                                  mi.presence);
    return clamp_to_half(vec4(lit * u_exposure.x, 0.0)).rgb;
}

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    uvec3 pos[SAMPLES];
    uint todo = 0u;
    for (int s = 0; s < SAMPLES; ++s) {
        float d = GB_FETCH(u_gb_depth, s).r;
#ifdef REVERSED_Z
        bool covered = d > 0.0;
#else
        bool covered = d < 1.0;
#endif
        todo |= covered ? (1u << uint(s)) : 0u;
        pos[s] = GB_FETCH(u_gb_p, s).xyz;
    }
    // One trip per distinct surface among the covered samples: one inside a surface, two
    // where an edge crosses the pixel. A do-while: llvmpipe runs a loop's body at least once
    // whatever its trip count (a `while` whose test comes first pays one more masked trip
    // than it has surfaces: measured 2 bodies for 1 trip in a micro-benchmark), so an empty
    // pixel's one trip (sample 0, weight 0) costs no more than a `while`'s exit did; its
    // result is selected away, never multiplied (an empty pixel's G-buffer texel holds
    // anything). Measured with the tile lists (CPU ms of this pass, 640x480 4x, medians of
    // 5): sample shot 279 vs 352 (while), lights_16 635 vs 674, lights_1 105 vs 147; without
    // tile lists lights_16 was slower this way (962 vs 830), the others faster.
    vec3 acc = vec3(0.0);
    do {
        int s = max(findLSB(todo), 0);
        uvec4 gp = GB_FETCH(u_gb_p, s);
        uint same = 0u;
        for (int t = 0; t < SAMPLES; ++t)
            same |= all(equal(pos[t], gp.xyz)) ? (1u << uint(t)) : 0u;
        same &= todo;
        todo &= ~same;
        vec3 c = shade_sample(px, s, gp);
        acc += same != 0u ? c * float(bitCount(same)) : vec3(0.0);
    } while (todo != 0u);
    o_color = vec4(acc / float(SAMPLES), 0.0);
}
