// One GGX-prefiltered level of a textured dome's lat-long (delegate/passes/dome_prefilter.py),
// the GPU twin of materials/environment.py prefilter_levels / _prefilter_level: per output
// texel direction n (= v = r), the n.l-weighted mean of the level's GGX-sampled directions,
// each read from the box pyramid of the clamped level 0 at the pyramid level whose texel solid
// angle matches the sample's (filtered importance sampling, Krivanek & Colbert 2008), with the
// same polar blend as _Pyramid._polar; plus the exact lobe-weighted sum over the excess of the
// brightest texels (split_bright / _bright_points), over the lobe's normalisation.
#define PI 3.14159265358979

layout(binding = 0) uniform sampler2D u_src;   // the clamped pyramid, levels stacked in rows
uniform vec2 u_atlas_inv;              // 1 / the atlas's size
#ifndef MAX_SAMPLES
#define MAX_SAMPLES 1024
#endif
#ifndef MAX_BRIGHT
#define MAX_BRIGHT 4096
#endif
// Uniform blocks, not storage buffers: llvmpipe reads a block element once for all lanes
// (a storage-buffer read in the loop measured ~2x the whole loop's cost).
// (lx, ly, lz, log2 omega_s) per kept sample, tangent space around n.
layout(std140, binding = 0) uniform Samples { vec4 samples[MAX_SAMPLES]; };
// Per bright sub-direction: its direction and its radiance x solid angle.
layout(std140, binding = 1) uniform BrightDirs { vec4 bright_dir[MAX_BRIGHT]; };
layout(std140, binding = 2) uniform BrightEnergy { vec4 bright_energy[MAX_BRIGHT]; };

uniform int u_h0;                      // level 0's height (its width is 2 h0)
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

// One level of _Pyramid._polar: bilinear at pyramid level k, u wrapping, v clamped, blended
// into the level's pole means beyond its outer rows' centres - all in one hardware bilinear
// lookup at mip 0 of the atlas. Level k's block (from row 2 h0 - 2 (h0 >> k) + 2 k) is its
// rows between a row of its -Y pole mean and one of its +Y pole mean, each row with a
// wrapped column on either side; beyond an outer row's centre v is stretched 2x, so the
// bilinear weight of the pole row is the twin's blend factor and reaches 1 at the pole.
// Mip 0 only: llvmpipe picks one mip per 2 x 2 quad for a per-lane level, so per-lane
// levels read through a mip chain come out wrong where neighbours' levels differ.
vec3 level(int k, vec2 uv) {
    int h = u_h0 >> k;
    float fh = float(h);
    float x = uv.x * float(2 * h) + 1.0;
    float y = uv.y * fh;
    y += max(y - (fh - 0.5), 0.0) - max(0.5 - y, 0.0);
    y += float(2 * u_h0 - 2 * h + 2 * k + 1);
    return textureLod(u_src, vec2(x, y) * u_atlas_inv, 0.0).rgb;
}

vec3 lookup(vec3 m, float lod) {
    float horiz = m.x * m.x + m.z * m.z;
    float lon = horiz > 1e-24 ? atan(m.x, m.z) : 0.0;
    // Latitude as atan2(y, |xz|): asin(y) of a unit vector.
    vec2 uv = vec2(0.5 - lon / (2.0 * PI), 0.5 + atan(m.y, sqrt(horiz)) / PI);
    lod = clamp(lod, 0.0, float(u_chain - 1));
    int k0 = min(int(floor(lod)), u_chain - 1);
    float f = lod - float(k0);
    // The two levels as a loop: one copy of the lookup's code (less to compile cold), and
    // one trip where the fraction is 0 (at the top level, or below level 0): a loop ends
    // once every lane of a vector is done, where an if would run both sides.
    vec3 c = level(k0, uv) * (1.0 - f);
    for (int k = k0 + 1; k < (f > 0.0 ? k0 + 2 : k0 + 1); ++k)
        c += level(k, uv) * f;
    return c;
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
        float nl = dot(n, bright_dir[j].xyz);
        float q = (u_a2 - 1.0) * (0.5 + 0.5 * nl) + 1.0;
        float w = u_a2 / (PI * q * q) * 0.25 * max(nl, 0.0);
        hot += w * bright_energy[j].rgb;
    }
    o_color = vec4(acc + hot * u_inv_norm, 1.0);
}
