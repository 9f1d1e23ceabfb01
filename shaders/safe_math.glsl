// Guards from shared/NUMERICS.md used by every surface.
vec3 safe_normalize(vec3 v, vec3 fallback) {
    float len2 = dot(v, v);
    return (len2 > 1e-20 && !isnan(len2) && !isinf(len2)) ? v * inversesqrt(len2) : fallback;
}
// fp16 targets overflow past 65504: keep colour finite before it is stored.
vec4 clamp_to_half(vec4 c) {
    c = mix(c, vec4(0.0), isnan(c));
    return clamp(c, vec4(0.0), vec4(65000.0));
}
