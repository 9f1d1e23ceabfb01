// Screen-space occlusion of the dome light (delegate/passes/ao_pass.py drives the stages).
//
// SSAO_STAGE 0, the geometry prepass (with mesh.vert.glsl, every opaque unmasked item at the
//   frame's single-sample size): the view depth d = -z_view (0 = nothing) and the view-space
//   normal, flipped to the side of the face the camera sees, as the main pass shades it.
// SSAO_STAGE 1, horizon-based occlusion (GTAO: Jimenez et al. 2016, "Practical Real-Time
//   Strategies for Accurate Indirect Occlusion"): per pixel SSAO_SLICES screen directions,
//   each a plane through the view vector; along both halves of a slice SSAO_STEPS depth
//   samples give the highest occluder above the tangent plane (the range check: full weight
//   up to the world radius, fading to none at SSAO_FADE_END times it; the search reaches that
//   far on screen), and the slice's visible part of the cosine lobe around the projected
//   normal is integrated in closed form. The result is the ratio of
//   the visible to the unoccluded cosine-weighted slice integrals, so an unoccluded pixel is
//   exactly 1 whatever its normal and slice directions (a flat plane never self-occludes).
//   Slice rotation and step jitter follow a 4x4 ordered pattern that stage 2 averages out.
// SSAO_STAGE 2, a 4x4 depth-aware box blur over the pattern (neighbours more than 4% of the
//   depth away are left out). Output of stages 1 and 2: (visibility, view depth) RG16F; the
//   main pass uses the visibility only where the depth is its own fragment's.
#ifndef SSAO_SLICES
#define SSAO_SLICES 2
#endif
#ifndef SSAO_STEPS
#define SSAO_STEPS 3
#endif
#ifndef SSAO_FADE_START
#define SSAO_FADE_START 1.0
#endif
#ifndef SSAO_FADE_END
#define SSAO_FADE_END 2.0
#endif
const float SSAO_PI = 3.14159265358979;

#if SSAO_STAGE == 0
#include "frame_constants.glsl"
in vec3 v_world_pos;
in vec3 v_normal;
layout(location = 0) out float o_depth;
layout(location = 1) out vec4 o_normal;
void main() {
    vec3 n = mat3(u_view) * v_normal;
    float len2 = dot(n, n);
    n = (len2 > 1e-20 && !isnan(len2) && !isinf(len2)) ? n * inversesqrt(len2)
                                                       : vec3(0.0, 0.0, 1.0);
    if (!gl_FrontFacing) n = -n;
    o_depth = -(u_view * vec4(v_world_pos, 1.0)).z;
    o_normal = vec4(n, 1.0);
}

#elif SSAO_STAGE == 1
layout(binding = 14) uniform sampler2D u_depth;    // R32F view depth (0: nothing)
layout(binding = 15) uniform sampler2D u_normal;   // RGBA16F view-space normal
uniform vec4 u_proj;       // P00, P11, then P02, P12 (perspective) or P03, P13 (orthographic)
uniform vec4 u_params;     // x: world radius, y: 1 if orthographic, z: largest radius in px
layout(location = 0) out vec2 o_ao;

// The view-space point of pixel ``px`` at view depth ``d`` (pixel centre).
vec3 view_point(ivec2 px, float d, vec2 size) {
    vec2 ndc = (vec2(px) + 0.5) / size * 2.0 - 1.0;
    if (u_params.y > 0.5) return vec3((ndc - u_proj.zw) / u_proj.xy, -d);
    return vec3((ndc + u_proj.zw) * d / u_proj.xy, -d);
}

// acos with |error| < 7e-5 rad (Abramowitz & Stegun 4.4.45), cheaper than the library one
// on llvmpipe; asin x = pi/2 - acos x.
float fast_acos(float x) {
    float a = abs(x);
    float r = sqrt(max(1.0 - a, 0.0)) * (1.5707288 + a * (-0.2121144 + a * (0.0742610 - 0.0187293 * a)));
    return x < 0.0 ? SSAO_PI - r : r;
}

// The cosine-weighted integral over one half of a slice, from the view vector to the
// horizon angle h, of a lobe around the projected normal at angle n (Jimenez et al. eq. 10).
float slice_arc(float h, float n) {
    return 0.25 * (cos(n) + 2.0 * h * sin(n) - cos(2.0 * h - n));
}

// The highest occluder along one half of a slice (screen direction ``dir``, px), as the sine
// of its elevation above the tangent plane within the slice: dot(delta, N) / (|delta| |N_s|)
// with N_s the normal projected into the slice (exact for a sample in the slice plane; for
// one snapped off it by its pixel, a sample on the tangent plane still gives exactly 0, so a
// plane never occludes itself). 0 = open to the normal's horizon.
float horizon(vec3 p, vec3 nrm, float pn_len, vec2 dir, float r_px, float jitter, vec2 size) {
    float best = 0.0;
    float radius = u_params.x;
    for (int j = 0; j < SSAO_STEPS; ++j) {
        float s = (float(j) + jitter) / float(SSAO_STEPS);
        float off = max(s * s * r_px, float(j) + 1.0);
        ivec2 q = ivec2(floor(gl_FragCoord.xy + dir * off));
        if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, ivec2(size)))) break;
        float dq = texelFetch(u_depth, q, 0).r;
        if (!(dq > 0.0)) continue;                    // nothing drawn there
        vec3 delta = view_point(q, dq, size) - p;
        float dist = length(delta);
        if (!(dist > 1e-6 * abs(p.z))) continue;
        // Range check: full weight up to the radius, fading to none at SSAO_FADE_END x it.
        float w = clamp((SSAO_FADE_END * radius - dist) /
                        ((SSAO_FADE_END - SSAO_FADE_START) * radius), 0.0, 1.0);
        best = max(best, w * clamp(dot(delta, nrm) / (dist * pn_len), -1.0, 1.0));
    }
    return best;
}

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec2 size = vec2(textureSize(u_depth, 0));
    float d = texelFetch(u_depth, px, 0).r;
    if (!(d > 0.0)) { o_ao = vec2(1.0, 0.0); return; }
    bool ortho = u_params.y > 0.5;
    vec3 p = view_point(px, d, size);
    vec3 nrm = texelFetch(u_normal, px, 0).xyz;
    vec3 v = ortho ? vec3(0.0, 0.0, 1.0) : normalize(-p);
    // The screen-space search reaches as far as the fade of the range check.
    float r_px = min(SSAO_FADE_END * u_params.x * u_proj.y * 0.5 * size.y / (ortho ? 1.0 : d),
                     u_params.z);
    if (!(r_px >= 1.0) || !(dot(nrm, nrm) > 0.5)) { o_ao = vec2(1.0, d); return; }

    // 4x4 ordered pattern: slice rotation and (decorrelated) step jitter.
    // (the 4x4 Bayer matrix from the 2x2 one, b2(x, y) = 2 (x ^ y) + y, without an array)
    ivec2 lo = px & 1, hi = (px >> 1) & 1;
    int cell = 4 * (2 * (lo.x ^ lo.y) + lo.y) + 2 * (hi.x ^ hi.y) + hi.y;
    float rot = (float(cell) + 0.5) / 16.0;
    float jitter = (float((cell * 7 + 5) & 15) + 0.5) / 16.0;

    float visible = 0.0, open_ = 0.0;
    for (int k = 0; k < SSAO_SLICES; ++k) {
        float phi = (float(k) + rot) * (SSAO_PI / float(SSAO_SLICES));
        vec2 dir = vec2(cos(phi), sin(phi));
        // The slice plane: the view vector and the view-space direction of the screen line.
        vec3 dir3 = vec3(dir.x / (u_proj.x * size.x), dir.y / (u_proj.y * size.y), 0.0);
        vec3 t = dir3 - dot(dir3, v) * v;
        float tl = length(t);
        if (!(tl > 1e-12)) continue;
        t /= tl;
        vec3 axis = cross(t, v);
        vec3 pn = nrm - axis * dot(nrm, axis);
        float pn_len = length(pn);
        if (!(pn_len > 1e-4)) continue;
        float n = sign(dot(pn, t)) * fast_acos(clamp(dot(pn, v) / pn_len, -1.0, 1.0));
        // Horizons: the normal's own (n +- pi/2) lowered by the occluders' elevations, never
        // past the view vector (it is open, or p would not be seen).
        // (n + pi/2 - asin e = n + acos e)
        float h1 = max(n + fast_acos(horizon(p, nrm, pn_len, dir, r_px, jitter, size)), 0.0);
        float h0 = min(n - fast_acos(horizon(p, nrm, pn_len, -dir, r_px, jitter, size)), 0.0);
        visible += pn_len * (slice_arc(h0, n) + slice_arc(h1, n));
        open_ += pn_len * (cos(n) + n * sin(n));      // both halves open to the normal's horizon
    }
    float ao = open_ > 1e-6 ? clamp(visible / open_, 0.0, 1.0) : 1.0;
    o_ao = vec2(ao, d);
}

#elif SSAO_STAGE == 2
layout(binding = 15) uniform sampler2D u_ao;       // RG16F (visibility, view depth)
layout(location = 0) out vec2 o_ao;
void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    ivec2 hi = textureSize(u_ao, 0) - 1;
    vec2 c = texelFetch(u_ao, px, 0).rg;
    if (!(c.y > 0.0)) { o_ao = vec2(1.0, 0.0); return; }
    float sum = 0.0, wsum = 0.0;
    for (int dy = -2; dy < 2; ++dy) {
        for (int dx = -2; dx < 2; ++dx) {
            vec2 s = texelFetch(u_ao, clamp(px + ivec2(dx, dy), ivec2(0), hi), 0).rg;
            float w = (s.y > 0.0 && abs(s.y - c.y) <= 0.04 * c.y) ? 1.0 : 0.0;
            sum += w * s.x;
            wsum += w;
        }
    }
    o_ao = vec2(wsum > 0.0 ? sum / wsum : c.x, c.y);
}
#endif
