// Weighted blended OIT, the composite (McGuire & Bavoil 2013): the translucent layers'
// weighted average colour covers 1 - prod(1 - a) of the pixel, plus their additive part, over
// the opaque result already in the colour target (blend ONE, ONE_MINUS_SRC_ALPHA). Under MSAA
// this runs per sample (gl_SampleID), before the colour resolve: each sample composites its
// own layers over its own opaque surface, so edges stay correct.
#if SAMPLES > 1
uniform sampler2DMS u_oit_accum;
uniform sampler2DMS u_oit_reveal;
#define FETCH(t) texelFetch(t, ivec2(gl_FragCoord.xy), gl_SampleID)
#else
uniform sampler2D u_oit_accum;
uniform sampler2D u_oit_reveal;
#define FETCH(t) texelFetch(t, ivec2(gl_FragCoord.xy), 0)
#endif

layout(location = 0) out vec4 o_color;

void main() {
    vec4 accum = FETCH(u_oit_accum);
    vec4 rev = FETCH(u_oit_reveal);
    float coverage = 1.0 - clamp(rev.a, 0.0, 1.0);
    // accum.a == 0 only where no layer has a > 0: then the coverage is 0 too.
    vec3 avg = accum.a > 1e-30 ? accum.rgb / accum.a : vec3(0.0);
    vec4 c = vec4(avg * coverage + rev.rgb, coverage);
    c = mix(c, vec4(0.0), isnan(c));
    o_color = clamp(c, vec4(0.0), vec4(65000.0));
}
