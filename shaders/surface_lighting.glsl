// The light loops of the single-pass effect: one loop per light group of the scene (the
// LIGHT_LOOPS define, delegate/passes/lighting.py light_groups / group_loops), each walking
// its lights' slots in the group table u_light_group / u_light_order of LightConstants. The
// trip count is data (on llvmpipe a loop with a uniform count costs what a compiled-in one
// does), so a program depends on which light types, shadow map kinds and filters the scene
// uses, never on how many lights it has. The group's choices are compile-time constants
// (true/false arguments), so each loop body holds only its own light model and lookup.
// The loops are do-while: a group always has a light, and llvmpipe runs a loop's body until
// every lane has left it, so a `for` whose test comes first pays one more (masked) body
// than it has lights - one light's whole cost per group (measured: a one-light scene drew
// 1.3-1.8x slower that way than unrolled).
// Light linking: bit k of the instance's mask says whether the light with link bit k lights
// it (an order entry's z; -1: a light without a bit, always linked).
#ifdef DEFERRED_LIGHTING
uint v_light_mask;      // the lighting pass: the mask of the G-buffer sample being shaded
#else
flat in uint v_light_mask;
#endif
#define LINKED(bit) ((bit) < 0 ? 1.0 : float((v_light_mask >> uint(max(bit, 0))) & 1u))

// The specular lobes of an area light (lights.glsl AREA_SPEC_FF): its LTC integral, or the
// representative-point lobe ("point"); EVAL##_ltc is the group's LTC twin of EVAL.
#ifdef AREA_SPECULAR_LTC
#define AREA_SPECULAR(EVAL, light, hit) EVAL##_ltc(light, surf, p, n, v, hit)
#else
#define AREA_SPECULAR(EVAL, light, hit) brdf_specular_area(surf, n, v, hit.l_specular, hit.widen)
#endif
#ifdef SPHERE_SPECULAR_LTC
#define SPHERE_SPECULAR(light, hit) eval_sphere_ltc(light, surf, p, n, v, hit)
#else
#define SPHERE_SPECULAR(light, hit) brdf_specular_area(surf, n, v, hit.l_specular, hit.widen)
#endif

// How a group's loop walks its lights. Everywhere but the tiled lighting pass: every entry
// of the group's range, do-while (a group always has a light). With LIGHT_TILES (the
// deferred lighting pass, passes/light_tiles.py): only the entries whose bits are set in the
// pixel's tile mask (u_light_tiles, layer g: two words, bit k = the group's k-th entry can
// reach the tile), lowest first, so the sum runs in the same order as the whole range. A tile
// whose mask is empty still runs one trip (llvmpipe runs a loop's body at least once
// whatever its trip count: measured, a `while` with 0 trips costs one body), on the group's
// first entry weighted 0 (GROUP_WEIGHT), which adds exactly nothing.
#ifdef LIGHT_TILES
layout(binding = 25) uniform usampler2DArray u_light_tiles;
#define GROUP_BEGIN(g) \
    uvec2 tm = texelFetch(u_light_tiles, ivec3(ivec2(gl_FragCoord.xy) / LIGHT_TILES, g), 0).xy; \
    float tw = (tm.x | tm.y) != 0u ? 1.0 : 0.0; \
    do { bool lo = tm.x != 0u; \
        int j = u_light_group[g].x + (lo ? findLSB(tm.x) \
                                         : (tm.y != 0u ? 32 + findLSB(tm.y) : 0)); \
        tm.y = lo ? tm.y : tm.y & (tm.y - 1u); tm.x &= tm.x - 1u;
#define GROUP_END } while ((tm.x | tm.y) != 0u);
#define GROUP_WEIGHT tw
#else
#define GROUP_BEGIN(g) int j = u_light_group[g].x, j_end = u_light_group[g].y; do {
#define GROUP_END ++j; } while (j < j_end);
#define GROUP_WEIGHT 1.0
#endif

// An order entry e: x the light's slot, y its cascade count, z its link bit, w its shadow
// record. Distant lights: slots 0-7 (u_distant[slot]).
#define SHADE_DISTANTS(g, SHADOWED, CASCADED, PCSS, LIMITED) \
    { GROUP_BEGIN(g) \
        ivec4 e = u_light_order[j]; int b = e.x; \
        DistantLight dl = u_distant[b]; \
        dl.irradiance.rgb *= LINKED(e.z) * GROUP_WEIGHT; \
        vec3 l = dl.direction.xyz; \
        float nl = max(dot(n, l), 0.0); \
        if (SHADOWED && nl > 0.0) \
            dl.irradiance.rgb *= CASCADED \
                ? shadow_tint_cascaded(e.w, e.y, p, n_geom, l, PCSS, LIMITED) \
                : shadow_tint_of(e.w, p, n_geom, l, false, true, PCSS, LIMITED); \
        vec3 fd, fs; brdf(surf, n, v, l, fd, fs); \
        direct_d += fd * dl.params.x * dl.irradiance.rgb * nl; \
        direct_s += fs * dl.params.y * dl.irradiance.rgb * nl; GROUP_END }

// Sphere lights: slots 8-71 (u_sphere[slot - 8]).
#define SHADE_SPHERES(g, SHADOWED, OMNI, PCSS, LIMITED) \
    { GROUP_BEGIN(g) \
        ivec4 e = u_light_order[j]; int b = e.x; \
        SphereLight sl = u_sphere[b - MAX_DISTANT_LIGHTS]; \
        sl.radiance.rgb *= LINKED(e.z) * GROUP_WEIGHT; \
        LightHit hit = eval_sphere(sl, p, n, v, surf.alpha); \
        if (SHADOWED && any(greaterThan(hit.e_diffuse + hit.e_specular, vec3(0.0)))) { \
            vec3 tint = shadow_tint_of(e.w, p, n_geom, hit.l_diffuse, OMNI, false, PCSS, \
                                       LIMITED); \
            hit.e_diffuse *= tint; hit.e_specular *= tint; } \
        if (any(greaterThan(hit.e_diffuse + hit.e_specular, vec3(0.0)))) { \
            vec3 fs = SPHERE_SPECULAR(sl, hit); \
            direct_d += brdf_diffuse(surf, n, v, hit.l_diffuse) * hit.e_diffuse * sl.params.x; \
            direct_s += fs * hit.e_specular * sl.params.y; } GROUP_END }

// Rect, disk and cylinder lights: slots 72-79 (u_rect[slot - 72]); EVAL is the group's model
// (eval_rect, eval_disk or eval_cylinder), so no light pays for the other two.
#define SHADE_AREAS(g, EVAL, SHADOWED, OMNI, PCSS, LIMITED) \
    { GROUP_BEGIN(g) \
        ivec4 e = u_light_order[j]; int b = e.x; \
        RectLight rl = u_rect[b - MAX_DISTANT_LIGHTS - MAX_SPHERE_LIGHTS]; \
        rl.radiance.rgb *= LINKED(e.z) * GROUP_WEIGHT; \
        LightHit hit = EVAL(rl, p, n, v, surf.alpha); \
        if (SHADOWED && any(greaterThan(hit.e_diffuse + hit.e_specular, vec3(0.0)))) { \
            vec3 tint = shadow_tint_of(e.w, p, n_geom, hit.l_diffuse, OMNI, false, PCSS, \
                                       LIMITED); \
            hit.e_diffuse *= tint; hit.e_specular *= tint; } \
        if (any(greaterThan(hit.e_diffuse + hit.e_specular, vec3(0.0)))) { \
            vec3 fs = AREA_SPECULAR(EVAL, rl, hit); \
            direct_d += brdf_diffuse(surf, n, v, hit.l_diffuse) * hit.e_diffuse * rl.params.x; \
            direct_s += fs * hit.e_specular * rl.params.y; } GROUP_END }

#ifndef LIGHT_LOOPS
#define LIGHT_LOOPS
#endif

// Direct light split into the diffuse lobe and the specular lobes (opacityMode transparent
// scales only the former by opacity).
void shade_lights(Surface surf, vec3 p, vec3 n, vec3 v, out vec3 direct_d, out vec3 direct_s,
                  vec3 n_geom) {
    direct_d = vec3(0.0);
    direct_s = vec3(0.0);
    LIGHT_LOOPS
}
