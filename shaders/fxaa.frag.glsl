// Post-process anti-aliasing of the resolved linear colour (RenderSettings.post_aa "fxaa";
// delegate/passes/post_aa_pass.py): FXAA in the manner of Lottes 2009 (FXAA 3.11, quality
// variant): local contrast from a perceptual luma, the edge's orientation from the 3x3
// second differences, a search along the edge for its ends, then one bilinear fetch across
// it, blended with the sub-pixel (single-texel feature) estimate. The colour is HDR and
// premultiplied: luma is taken of x / (1 + x) (so a sun-bright highlight does not dominate
// every edge), while the blend itself mixes the linear premultiplied RGBA.
uniform sampler2D u_color;     // bilinear, clamp to edge
layout(location = 0) out vec4 o_color;

const float EDGE_THRESHOLD = 0.125;       // of the local maximum luma
const float EDGE_THRESHOLD_MIN = 0.0312;
const float SUBPIX = 0.75;
const int SEARCH_STEPS = 10;
const float STEP[10] = float[10](1.0, 1.0, 1.0, 1.0, 1.5, 2.0, 2.0, 2.0, 4.0, 8.0);

float luma(vec4 c) {
    float l = dot(c.rgb, vec3(0.2126, 0.7152, 0.0722));
    l = (isnan(l) || l < 0.0) ? 0.0 : (isinf(l) ? 1e30 : l);
    return sqrt(l / (1.0 + l));
}

vec4 fetch(ivec2 p) {
    return texelFetch(u_color, clamp(p, ivec2(0), textureSize(u_color, 0) - 1), 0);
}

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec2 texel = 1.0 / vec2(textureSize(u_color, 0));
    vec2 uv = (vec2(p) + 0.5) * texel;
    vec4 c_m = fetch(p);
    float l_m = luma(c_m);
    float l_n = luma(fetch(p + ivec2(0, 1))), l_s = luma(fetch(p + ivec2(0, -1)));
    float l_e = luma(fetch(p + ivec2(1, 0))), l_w = luma(fetch(p + ivec2(-1, 0)));
    float l_max = max(l_m, max(max(l_n, l_s), max(l_e, l_w)));
    float l_min = min(l_m, min(min(l_n, l_s), min(l_e, l_w)));
    float range = l_max - l_min;
    if (range < max(EDGE_THRESHOLD_MIN, l_max * EDGE_THRESHOLD)) {
        o_color = c_m;
        return;
    }
    float l_ne = luma(fetch(p + ivec2(1, 1))), l_nw = luma(fetch(p + ivec2(-1, 1)));
    float l_se = luma(fetch(p + ivec2(1, -1))), l_sw = luma(fetch(p + ivec2(-1, -1)));

    // Sub-pixel aliasing: how far the centre stands out of its 3x3 low-pass.
    float l_avg = (2.0 * (l_n + l_s + l_e + l_w) + l_ne + l_nw + l_se + l_sw) / 12.0;
    float sub = clamp(abs(l_avg - l_m) / range, 0.0, 1.0);
    sub = smoothstep(0.0, 1.0, sub);
    float sub_blend = sub * sub * SUBPIX;

    // Orientation: horizontal edge (luma changes along y) or vertical.
    float edge_h = abs(l_nw - 2.0 * l_w + l_sw) + 2.0 * abs(l_n - 2.0 * l_m + l_s)
                 + abs(l_ne - 2.0 * l_e + l_se);
    float edge_v = abs(l_nw - 2.0 * l_n + l_ne) + 2.0 * abs(l_w - 2.0 * l_m + l_e)
                 + abs(l_sw - 2.0 * l_s + l_se);
    bool horizontal = edge_h >= edge_v;
    float l_pos = horizontal ? l_n : l_e;          // the neighbour on the positive side
    float l_neg = horizontal ? l_s : l_w;
    float g_pos = abs(l_pos - l_m), g_neg = abs(l_neg - l_m);
    bool positive = g_pos >= g_neg;
    float gradient = 0.25 * max(g_pos, g_neg);
    float step_len = horizontal ? texel.y : texel.x;
    float l_local = 0.5 * ((positive ? l_pos : l_neg) + l_m);
    if (!positive) step_len = -step_len;

    // Walk along the edge (half a texel across it) in both directions to its ends.
    vec2 uv_edge = uv + (horizontal ? vec2(0.0, 0.5 * step_len) : vec2(0.5 * step_len, 0.0));
    vec2 along = horizontal ? vec2(texel.x, 0.0) : vec2(0.0, texel.y);
    vec2 uv1 = uv_edge - along, uv2 = uv_edge + along;
    float d1 = luma(texture(u_color, uv1)) - l_local;
    float d2 = luma(texture(u_color, uv2)) - l_local;
    bool done1 = abs(d1) >= gradient, done2 = abs(d2) >= gradient;
    for (int i = 1; i < SEARCH_STEPS && !(done1 && done2); ++i) {
        if (!done1) {
            uv1 -= along * STEP[i];
            d1 = luma(texture(u_color, uv1)) - l_local;
            done1 = abs(d1) >= gradient;
        }
        if (!done2) {
            uv2 += along * STEP[i];
            d2 = luma(texture(u_color, uv2)) - l_local;
            done2 = abs(d2) >= gradient;
        }
    }
    float dist1 = horizontal ? uv.x - uv1.x : uv.y - uv1.y;
    float dist2 = horizontal ? uv2.x - uv.x : uv2.y - uv.y;
    bool nearer1 = dist1 < dist2;
    float dist = min(dist1, dist2);
    float span = dist1 + dist2;
    // Only the end whose luma moves away from the centre's side marks a real edge end.
    bool centre_smaller = l_m < l_local;
    bool good = ((nearer1 ? d1 : d2) < 0.0) != centre_smaller;
    float edge_blend = good ? 0.5 - dist / max(span, 1e-12) : 0.0;
    float blend = max(edge_blend, sub_blend);
    vec2 uv_out = uv + (horizontal ? vec2(0.0, blend * step_len) : vec2(blend * step_len, 0.0));
    vec4 c = texture(u_color, uv_out);
    o_color = any(isnan(c)) || any(isinf(c)) ? c_m : c;
}
