// Resolve of the main pass's targets to the frame: each frame pixel covers SUPERSAMPLE x
// SUPERSAMPLE texels of the main targets (RenderSettings.supersample), each with SAMPLES
// MSAA samples (MSAA: multisampled targets). Colour is the mean of all of them, a box filter
// over the pixel as the reference renderer's (non-finite samples dropped, so one Inf cannot
// turn a pixel NaN); data AOVs take the nearest-to-camera covered sample, never a blend of
// two surfaces.
#if MSAA
#define TARGET sampler2DMS
#define UTARGET usampler2DMS
#define FETCH(t, p, s) texelFetch(t, p, s)
#else
#define TARGET sampler2D
#define UTARGET usampler2D
#define FETCH(t, p, s) texelFetch(t, p, 0)
#endif
uniform TARGET u_color;
#ifdef RESOLVE_DEPTH
uniform TARGET u_depth;
#endif
#ifdef RESOLVE_NORMAL
uniform TARGET u_normal;
#endif
#ifdef RESOLVE_PRIMID
uniform UTARGET u_prim_id;
#endif

layout(location = 0) out vec4 o_color;
#ifdef RESOLVE_DEPTH
layout(location = RESOLVE_DEPTH) out float o_depth;
#endif
#ifdef RESOLVE_NORMAL
layout(location = RESOLVE_NORMAL) out vec4 o_normal;
#endif
#ifdef RESOLVE_PRIMID
layout(location = RESOLVE_PRIMID) out uint o_prim_id;
#endif

void main() {
    ivec2 base = ivec2(gl_FragCoord.xy) * SUPERSAMPLE;
    vec4 sum = vec4(0.0);
    for (int j = 0; j < SUPERSAMPLE; ++j)
        for (int i = 0; i < SUPERSAMPLE; ++i)
            for (int s = 0; s < SAMPLES; ++s) {
                vec4 c = FETCH(u_color, base + ivec2(i, j), s);
                sum += any(isnan(c)) || any(isinf(c)) ? vec4(0.0) : c;
            }
    o_color = sum / float(SAMPLES * SUPERSAMPLE * SUPERSAMPLE);
#if defined(RESOLVE_DEPTH) || defined(RESOLVE_NORMAL) || defined(RESOLVE_PRIMID)
    ivec2 best_p = base;
    int best = 0;
#ifdef RESOLVE_DEPTH
    float best_d = 3.4e38;
    for (int j = 0; j < SUPERSAMPLE; ++j)
        for (int i = 0; i < SUPERSAMPLE; ++i)
            for (int s = 0; s < SAMPLES; ++s) {
                float d = FETCH(u_depth, base + ivec2(i, j), s).r;
                if (d > 0.0 && d < best_d) { best_d = d; best_p = base + ivec2(i, j); best = s; }
            }
    o_depth = FETCH(u_depth, best_p, best).r;
#endif
#ifdef RESOLVE_NORMAL
    o_normal = FETCH(u_normal, best_p, best);
#endif
#ifdef RESOLVE_PRIMID
    o_prim_id = FETCH(u_prim_id, best_p, best).r;
#endif
#endif
}
