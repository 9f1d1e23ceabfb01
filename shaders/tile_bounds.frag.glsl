// The per-tile bounds of the deferred lighting pass's light lists (passes/light_tiles.py):
// one fragment per 4x4 pixel block, the world-space box of every covered G-buffer sample's
// position in it - exactly the points the lighting pass shades (deferred_lighting.frag.glsl
// reads the same position bits and the same coverage test). Read back by the CPU, which
// merges the blocks of a tile and culls the lights against the tiles' boxes. (Blocks, not
// whole tiles: a target of one fragment per tile is one of llvmpipe's 64x64 bins, drawn by
// one thread.)
#if SAMPLES > 1
layout(binding = 16) uniform usampler2DMS u_gb_p;
layout(binding = 19) uniform sampler2DMS u_gb_depth;
#define GB_FETCH(t, q, s) texelFetch(t, q, s)
#else
layout(binding = 16) uniform usampler2D u_gb_p;
layout(binding = 19) uniform sampler2D u_gb_depth;
#define GB_FETCH(t, q, s) texelFetch(t, q, 0)
#endif

layout(location = 0) out vec4 o_min;     // xyz: the box's low corner; w: covered samples
layout(location = 1) out vec4 o_max;     // xyz: its high corner

void main() {
#if SAMPLES > 1
    ivec2 size = textureSize(u_gb_depth);
#else
    ivec2 size = textureSize(u_gb_depth, 0);
#endif
    ivec2 t0 = ivec2(gl_FragCoord.xy) * 4;
    vec3 lo = vec3(3.0e38), hi = vec3(-3.0e38);
    float n = 0.0;
    for (int y = 0; y < 4; ++y) {
        for (int x = 0; x < 4; ++x) {
            ivec2 q = min(t0 + ivec2(x, y), size - 1);
            for (int s = 0; s < SAMPLES; ++s) {
                float d = GB_FETCH(u_gb_depth, q, s).r;
#ifdef REVERSED_Z
                bool covered = d > 0.0;
#else
                bool covered = d < 1.0;
#endif
                vec3 p = uintBitsToFloat(GB_FETCH(u_gb_p, q, s).xyz);
                lo = covered ? min(lo, p) : lo;
                hi = covered ? max(hi, p) : hi;
                n += covered ? 1.0 : 0.0;
            }
        }
    }
    o_min = vec4(lo, n);
    o_max = vec4(hi, 0.0);
}
