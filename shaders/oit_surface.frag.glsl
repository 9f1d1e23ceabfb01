// Weighted blended order-independent transparency (McGuire & Bavoil 2013, "Weighted Blended
// Order-Independent Transparency", JCGT 2(2)): the translucent surfaces of the frame are
// drawn in any order into two accumulation targets, composited over the opaque result by
// oit_composite.frag.glsl. The surface itself is the unchanged single-pass effect: its main()
// is renamed and run first, then its premultiplied colour is turned into the OIT terms.
//
// Target 0 (RGBA32F, blend ONE, ONE):          sum of (P_cov, a) * w(z, a)
// Target 1 (RGBA32F, RGB: ONE, ONE; A: ZERO, ONE_MINUS_SRC_ALPHA):
//                                              rgb = sum of P_add, a = prod of (1 - a)
// with P the premultiplied radiance and a the opacity of the fragment. P is split into a part
// the "over" average can carry (P_cov) and a purely additive rest (P_add): for a >= OIT_MIN_ALPHA
// P_cov = P (the paper's method exactly); below, P_cov = P a / OIT_MIN_ALPHA and the rest is
// added unweighted, so an opacity-0 glass keeps its reflection (the paper's average would be
// 0 / 0 there). A single layer composites exactly whatever a is.
#define main hdfx_surface_main
#include "preview_surface.frag.glsl"
#undef main

#ifndef OIT_MIN_ALPHA
#define OIT_MIN_ALPHA 0.01
#endif

layout(location = 1) out vec4 o_oit_reveal;

// The paper's eq. (7): depth weight from the view-space distance |z| (scene units), times a.
float oit_weight(float z, float a) {
    float d = abs(z);
    float g = 10.0 / (1e-5 + pow(d / 5.0, 2.0) + pow(d / 200.0, 6.0));
    return a * clamp(g, 1e-2, 3e3);
}

void main() {
    hdfx_surface_main();               // writes o_color: premultiplied radiance, opacity
    vec4 p = o_color;
    float a = clamp(p.a, 0.0, 1.0);
    float z = (u_view * vec4(v_world_pos, 1.0)).z;
    float k = min(a / OIT_MIN_ALPHA, 1.0);
    vec3 p_cov = p.rgb * k;
    float w = oit_weight(z, a);
    o_color = vec4(p_cov * w, a * w);
    o_oit_reveal = vec4(p.rgb - p_cov, a);
}
