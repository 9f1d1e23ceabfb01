// MSAA resolve: colour is the mean of the samples (non-finite samples dropped, so one Inf
// cannot turn a pixel NaN); data AOVs take the nearest-to-camera covered sample, never a
// blend of two surfaces.
uniform sampler2DMS u_color;
#ifdef RESOLVE_DEPTH
uniform sampler2DMS u_depth;
#endif
#ifdef RESOLVE_NORMAL
uniform sampler2DMS u_normal;
#endif
#ifdef RESOLVE_PRIMID
uniform usampler2DMS u_prim_id;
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
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 sum = vec4(0.0);
    for (int s = 0; s < SAMPLES; ++s) {
        vec4 c = texelFetch(u_color, p, s);
        sum += any(isnan(c)) || any(isinf(c)) ? vec4(0.0) : c;
    }
    o_color = sum / float(SAMPLES);
#if defined(RESOLVE_DEPTH) || defined(RESOLVE_NORMAL) || defined(RESOLVE_PRIMID)
    int best = 0;
#ifdef RESOLVE_DEPTH
    float best_d = 3.4e38;
    for (int s = 0; s < SAMPLES; ++s) {
        float d = texelFetch(u_depth, p, s).r;
        if (d > 0.0 && d < best_d) { best_d = d; best = s; }
    }
    o_depth = texelFetch(u_depth, p, best).r;
#endif
#ifdef RESOLVE_NORMAL
    o_normal = texelFetch(u_normal, p, best);
#endif
#ifdef RESOLVE_PRIMID
    o_prim_id = texelFetch(u_prim_id, p, best).r;
#endif
#endif
}
