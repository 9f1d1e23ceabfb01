// The light loop of the single-pass effect, unrolled with constant indices (a dynamically
// indexed sampler array inside loops crashed llvmpipe's compiler): each light is one block
// compiled in only when its index is below the per-type count of the shader key.
// Light linking: bit b of the instance's mask says whether light b lights it.
flat in uint v_light_mask;
#define LINKED(b) float((v_light_mask >> uint(b)) & 1u)

#define SHADE_DISTANT(i) { \
    DistantLight dl = u_distant[i]; \
    dl.irradiance.rgb *= LINKED(i); \
    vec3 l = dl.direction.xyz; \
    float nl = max(dot(n, l), 0.0); \
    if (((DISTANT_SHADOW_MASK >> i) & 1) != 0 && nl > 0.0) \
        dl.irradiance.rgb *= shadow_tint(i, p, n_geom, l); \
    vec3 fd, fs; brdf(surf, n, v, l, fd, fs); \
    direct_d += fd * dl.params.x * dl.irradiance.rgb * nl; \
    direct_s += fs * dl.params.y * dl.irradiance.rgb * nl; }

#define SHADE_SPHERE(i) { \
    SphereLight sl = u_sphere[i]; \
    sl.radiance.rgb *= LINKED(8 + i); \
    LightHit hit = eval_sphere(sl, p, n, v, surf.alpha); \
    if (((SPHERE_SHADOW_MASK >> i) & 1) != 0 \
            && any(greaterThan(hit.e_diffuse + hit.e_specular, vec3(0.0)))) { \
        vec3 tint = shadow_tint(8 + i, p, n_geom, hit.l_diffuse); \
        hit.e_diffuse *= tint; hit.e_specular *= tint; } \
    if (any(greaterThan(hit.e_diffuse + hit.e_specular, vec3(0.0)))) { \
        vec3 fs = brdf_specular_area(surf, n, v, hit.l_specular, hit.widen); \
        direct_d += brdf_diffuse(surf, n, v, hit.l_diffuse) * hit.e_diffuse * sl.params.x; \
        direct_s += fs * hit.e_specular * sl.params.y; } }

#define SHADE_RECT(i) { \
    RectLight rl = u_rect[i]; \
    rl.radiance.rgb *= LINKED(24 + i); \
    LightHit hit = rl.emit.w > 1.5 ? eval_cylinder(rl, p, n, v, surf.alpha) \
                 : rl.emit.w > 0.5 ? eval_disk(rl, p, n, v, surf.alpha) \
                                   : eval_rect(rl, p, n, v, surf.alpha); \
    if (((RECT_SHADOW_MASK >> i) & 1) != 0 \
            && any(greaterThan(hit.e_diffuse + hit.e_specular, vec3(0.0)))) { \
        vec3 tint = shadow_tint(24 + i, p, n_geom, hit.l_diffuse); \
        hit.e_diffuse *= tint; hit.e_specular *= tint; } \
    if (any(greaterThan(hit.e_diffuse + hit.e_specular, vec3(0.0)))) { \
        vec3 fs = brdf_specular_area(surf, n, v, hit.l_specular, hit.widen); \
        direct_d += brdf_diffuse(surf, n, v, hit.l_diffuse) * hit.e_diffuse * rl.params.x; \
        direct_s += fs * hit.e_specular * rl.params.y; } }

// Direct light split into the diffuse lobe and the specular lobes (opacityMode transparent
// scales only the former by opacity).
void shade_lights(Surface surf, vec3 p, vec3 n, vec3 v, out vec3 direct_d, out vec3 direct_s,
                  vec3 n_geom) {
    direct_d = vec3(0.0);
    direct_s = vec3(0.0);
#if NUM_DISTANT_LIGHTS > 0
    SHADE_DISTANT(0)
#endif
#if NUM_DISTANT_LIGHTS > 1
    SHADE_DISTANT(1)
#endif
#if NUM_DISTANT_LIGHTS > 2
    SHADE_DISTANT(2)
#endif
#if NUM_DISTANT_LIGHTS > 3
    SHADE_DISTANT(3)
#endif
#if NUM_DISTANT_LIGHTS > 4
    SHADE_DISTANT(4)
#endif
#if NUM_DISTANT_LIGHTS > 5
    SHADE_DISTANT(5)
#endif
#if NUM_DISTANT_LIGHTS > 6
    SHADE_DISTANT(6)
#endif
#if NUM_DISTANT_LIGHTS > 7
    SHADE_DISTANT(7)
#endif
#if NUM_SPHERE_LIGHTS > 0
    SHADE_SPHERE(0)
#endif
#if NUM_SPHERE_LIGHTS > 1
    SHADE_SPHERE(1)
#endif
#if NUM_SPHERE_LIGHTS > 2
    SHADE_SPHERE(2)
#endif
#if NUM_SPHERE_LIGHTS > 3
    SHADE_SPHERE(3)
#endif
#if NUM_SPHERE_LIGHTS > 4
    SHADE_SPHERE(4)
#endif
#if NUM_SPHERE_LIGHTS > 5
    SHADE_SPHERE(5)
#endif
#if NUM_SPHERE_LIGHTS > 6
    SHADE_SPHERE(6)
#endif
#if NUM_SPHERE_LIGHTS > 7
    SHADE_SPHERE(7)
#endif
#if NUM_SPHERE_LIGHTS > 8
    SHADE_SPHERE(8)
#endif
#if NUM_SPHERE_LIGHTS > 9
    SHADE_SPHERE(9)
#endif
#if NUM_SPHERE_LIGHTS > 10
    SHADE_SPHERE(10)
#endif
#if NUM_SPHERE_LIGHTS > 11
    SHADE_SPHERE(11)
#endif
#if NUM_SPHERE_LIGHTS > 12
    SHADE_SPHERE(12)
#endif
#if NUM_SPHERE_LIGHTS > 13
    SHADE_SPHERE(13)
#endif
#if NUM_SPHERE_LIGHTS > 14
    SHADE_SPHERE(14)
#endif
#if NUM_SPHERE_LIGHTS > 15
    SHADE_SPHERE(15)
#endif
#if defined(NUM_RECT_LIGHTS) && NUM_RECT_LIGHTS > 0
    SHADE_RECT(0)
#endif
#if defined(NUM_RECT_LIGHTS) && NUM_RECT_LIGHTS > 1
    SHADE_RECT(1)
#endif
#if defined(NUM_RECT_LIGHTS) && NUM_RECT_LIGHTS > 2
    SHADE_RECT(2)
#endif
#if defined(NUM_RECT_LIGHTS) && NUM_RECT_LIGHTS > 3
    SHADE_RECT(3)
#endif
#if defined(NUM_RECT_LIGHTS) && NUM_RECT_LIGHTS > 4
    SHADE_RECT(4)
#endif
#if defined(NUM_RECT_LIGHTS) && NUM_RECT_LIGHTS > 5
    SHADE_RECT(5)
#endif
#if defined(NUM_RECT_LIGHTS) && NUM_RECT_LIGHTS > 6
    SHADE_RECT(6)
#endif
#if defined(NUM_RECT_LIGHTS) && NUM_RECT_LIGHTS > 7
    SHADE_RECT(7)
#endif
}
