// One GGX-prefiltered level of a textured dome's lat-long (delegate/passes/dome_prefilter.py),
// the GPU twin of materials/environment.py prefilter_levels / _prefilter_level: per output
// texel direction n (= v = r), the n.l-weighted mean of the level's GGX-sampled directions,
// each read from the box pyramid of the clamped level 0 at the pyramid level whose texel solid
// angle matches the sample's (filtered importance sampling, Krivanek & Colbert 2008), with the
// same polar blend as _Pyramid._polar; plus the exact lobe-weighted sum over the excess of the
// brightest texels (split_bright / _bright_points), over the lobe's normalisation.
#ifndef MAX_CHAIN
#define MAX_CHAIN 16
#endif
#define PI 3.14159265358979

layout(binding = 0) uniform sampler2D u_src;   // the clamped pyramid, levels stacked in rows
uniform ivec4 u_levels[MAX_CHAIN];     // per level: width, height, its first row in u_src
// (lx, ly, lz, log2 omega_s) per kept sample, tangent space around n.
layout(std430, binding = 0) readonly buffer Samples { vec4 samples[]; };
// Per bright sub-direction: (direction, 0), (radiance x solid angle, 0).
layout(std430, binding = 1) readonly buffer Bright { vec4 bright[]; };

uniform vec4 u_poles[2 * MAX_CHAIN];   // rgb: per pyramid level, the mean of its -Y / +Y rows
uniform vec2 u_size;                   // the output level's width, height
uniform int u_chain;                   // pyramid levels
uniform int u_samples_n;
uniform int u_bright_n;
uniform float u_a2;                    // alpha^2 of the level
uniform float u_inv_lz;                // 1 / sum of the kept samples' lz
uniform float u_inv_norm;              // 1 / _lobe_norm(alpha)
uniform float u_texel0;                // 2 pi^2 / (w0 h0): a level-0 texel's solid angle / sin
uniform float u_min_sin;               // pi / h0

out vec4 o_color;

// Bilinear at pyramid level k, u wrapping and v clamped (_Pyramid._level), from texel
// fetches of the level's rows in the atlas: every fetch at mip 0, as llvmpipe picks one mip
// per 2 x 2 quad for a per-lane level (neighbours reading other levels read the wrong one).
vec3 level(int k, vec2 uv) {
    ivec4 L = u_levels[k];                 // width, height, first atlas row
    vec2 f = uv * vec2(L.xy) - 0.5;
    vec2 i0 = floor(f);
    vec2 w = f - i0;
    int x0 = int(i0.x) - L.x * int(floor(i0.x / float(L.x)));
    x0 = clamp(x0, 0, L.x - 1);
    int x1 = x0 + 1 == L.x ? 0 : x0 + 1;
    int y0 = clamp(int(i0.y), 0, L.y - 1) + L.z;
    int y1 = clamp(int(i0.y) + 1, 0, L.y - 1) + L.z;
    vec3 c = mix(mix(texelFetch(u_src, ivec2(x0, y0), 0).rgb,
                     texelFetch(u_src, ivec2(x1, y0), 0).rgb, w.x),
                 mix(texelFetch(u_src, ivec2(x0, y1), 0).rgb,
                     texelFetch(u_src, ivec2(x1, y1), 0).rgb, w.x), w.y);
    float edge = 0.5 / float(L.y);
    float over = clamp(max(uv.y - (1.0 - edge), edge - uv.y) / edge, 0.0, 1.0);
    vec3 pole = u_poles[2 * k + (uv.y > 0.5 ? 1 : 0)].rgb;
    return mix(c, pole, over);
}

vec3 lookup(vec3 m, float lod) {
    float horiz = m.x * m.x + m.z * m.z;
    float lon = horiz > 1e-24 ? atan(m.x, m.z) : 0.0;
    // Latitude as atan2(y, |xz|): the same as asin(y) of a unit vector, and exact to the
    // rounding (llvmpipe's asin strays by degrees in places).
    vec2 uv = vec2(0.5 - lon / (2.0 * PI), 0.5 + atan(m.y, sqrt(horiz)) / PI);
    float top = float(u_chain - 1);
    lod = clamp(lod, 0.0, top);
    int k0 = min(int(floor(lod)), u_chain - 1);
    int k1 = min(k0 + 1, u_chain - 1);
    return mix(level(k0, uv), level(k1, uv), lod - float(k0));
}

void main() {
    vec2 ut = gl_FragCoord.xy / u_size;
    float lon = PI * (1.0 - 2.0 * ut.x);
    float lat = PI * (ut.y - 0.5);
    vec3 n = vec3(cos(lat) * sin(lon), sin(lat), cos(lat) * cos(lon));
    // Branchless orthonormal basis around n (Duff et al. 2017), as the numpy twin.
    float sgn = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (sgn + n.z);
    float b = n.x * n.y * a;
    vec3 t = vec3(1.0 + sgn * n.x * n.x * a, sgn * b, -sgn * n.x);
    vec3 bt = vec3(b, sgn + n.y * n.y * a, -n.y);
    vec3 acc = vec3(0.0);
    for (int i = 0; i < u_samples_n; ++i) {
        vec4 s = samples[i];
        vec3 l = t * s.x + bt * s.y + n * s.z;
        float sin_c = sqrt(max(1.0 - l.y * l.y, 0.0));
        float omega_p = u_texel0 * max(sin_c, u_min_sin);
        acc += lookup(l, 0.5 * (s.w - log2(omega_p))) * s.z;
    }
    acc *= u_inv_lz;
    vec3 hot = vec3(0.0);
    for (int j = 0; j < u_bright_n; ++j) {
        // n = v: h = (n + l) / |n + l|, so (n.h)^2 = (1 + n.l) / 2 (the twin's hv formula).
        float nl = dot(n, bright[2 * j].xyz);
        float q = (u_a2 - 1.0) * (0.5 + 0.5 * nl) + 1.0;
        float w = u_a2 / (PI * q * q) * 0.25 * max(nl, 0.0);
        hot += w * bright[2 * j + 1].rgb;
    }
    o_color = vec4(acc + hot * u_inv_norm, 1.0);
}
