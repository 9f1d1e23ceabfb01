// The deferred path's G-buffer (delegate/passes/deferred.py), per MSAA sample, beside the
// frame's colour (location 0: the emitted part, premultiplied, and the coverage alpha that
// alpha-to-coverage reads) and its data AOVs:
//   GB_P (RGBA32UI): xyz the world position's float bits (exact: equal across the samples
//                    one fragment covered, so they also tell the pixel's surfaces apart),
//                    w the instance's light-link mask
//   GB_A (RGBA32UI): halves (diffuse.r, diffuse.g), (diffuse.b, opacity code),
//                    specular workflow: (spec.r, spec.g), (spec.b, roughness);
//                    metallic workflow:  (metallic, -1),   (0, roughness)
//   GB_B (RGBA32UI): halves (clearcoat, clearcoat roughness), (ior, occlusion),
//                    snorm16 octahedral shading normal, snorm16 octahedral geometric normal
// The opacity code is the opacity for opacityMode presence, -1 - opacity for transparent.
vec2 oct_sign(vec2 v) { return vec2(v.x >= 0.0 ? 1.0 : -1.0, v.y >= 0.0 ? 1.0 : -1.0); }
vec2 oct_encode(vec3 n) {
    n /= max(abs(n.x) + abs(n.y) + abs(n.z), 1e-30);
    return n.z >= 0.0 ? n.xy : (1.0 - abs(n.yx)) * oct_sign(n.xy);
}
vec3 oct_decode(vec2 e) {
    vec3 n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    if (n.z < 0.0) n.xy = (1.0 - abs(n.yx)) * oct_sign(n.xy);
    return normalize(n);
}
