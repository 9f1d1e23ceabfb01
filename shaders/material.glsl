// Material constants (std430, binding 1): one block per material, indexed by the instance's
// material slot, so materials that share a program differ only in data (a value change never
// recompiles). Texture parameters live here too, so a texture swap never recompiles either.
// TextureSlot, Material, the Materials buffer, MAX_TEXTURES and the SRC_* / TEX_* codes:
// material_block.glsl (declared once in materials/layout.py and emitted from there).
#include "material_block.glsl"

#define HDFX_CAT_(a, b) a##b
#define HDFX_CAT(a, b) HDFX_CAT_(a, b)
// Its own pasting macro: HDFX_PV is expanded inside HDFX_CAT expansions (TEX below), where
// a nested HDFX_CAT would not be expanded again.
#define HDFX_PV_(K) v_pv##K
#define HDFX_PV(K) HDFX_PV_(K)

// One sampler per texture slot the shader key uses (TEX<k>_KIND: 2D or a UDIM array), on
// units 4..11, and the coordinate set each slot reads (TEX<k>_ST: a primvar stream; else
// the mesh's main st). Unrolled: no dynamically indexed sampler arrays.
#ifdef TEX0_KIND
#if TEX0_KIND == TEX_UDIM
layout(binding = 4) uniform sampler2DArray u_tex0;
#else
layout(binding = 4) uniform sampler2D u_tex0;
#endif
#ifdef TEX0_ST
#define TEX_ST0 HDFX_PV(TEX0_ST).xy
#else
#define TEX_ST0 v_st
#endif
#endif
#ifdef TEX1_KIND
#if TEX1_KIND == TEX_UDIM
layout(binding = 5) uniform sampler2DArray u_tex1;
#else
layout(binding = 5) uniform sampler2D u_tex1;
#endif
#ifdef TEX1_ST
#define TEX_ST1 HDFX_PV(TEX1_ST).xy
#else
#define TEX_ST1 v_st
#endif
#endif
#ifdef TEX2_KIND
#if TEX2_KIND == TEX_UDIM
layout(binding = 6) uniform sampler2DArray u_tex2;
#else
layout(binding = 6) uniform sampler2D u_tex2;
#endif
#ifdef TEX2_ST
#define TEX_ST2 HDFX_PV(TEX2_ST).xy
#else
#define TEX_ST2 v_st
#endif
#endif
#ifdef TEX3_KIND
#if TEX3_KIND == TEX_UDIM
layout(binding = 7) uniform sampler2DArray u_tex3;
#else
layout(binding = 7) uniform sampler2D u_tex3;
#endif
#ifdef TEX3_ST
#define TEX_ST3 HDFX_PV(TEX3_ST).xy
#else
#define TEX_ST3 v_st
#endif
#endif
#ifdef TEX4_KIND
#if TEX4_KIND == TEX_UDIM
layout(binding = 8) uniform sampler2DArray u_tex4;
#else
layout(binding = 8) uniform sampler2D u_tex4;
#endif
#ifdef TEX4_ST
#define TEX_ST4 HDFX_PV(TEX4_ST).xy
#else
#define TEX_ST4 v_st
#endif
#endif
#ifdef TEX5_KIND
#if TEX5_KIND == TEX_UDIM
layout(binding = 9) uniform sampler2DArray u_tex5;
#else
layout(binding = 9) uniform sampler2D u_tex5;
#endif
#ifdef TEX5_ST
#define TEX_ST5 HDFX_PV(TEX5_ST).xy
#else
#define TEX_ST5 v_st
#endif
#endif
#ifdef TEX6_KIND
#if TEX6_KIND == TEX_UDIM
layout(binding = 10) uniform sampler2DArray u_tex6;
#else
layout(binding = 10) uniform sampler2D u_tex6;
#endif
#ifdef TEX6_ST
#define TEX_ST6 HDFX_PV(TEX6_ST).xy
#else
#define TEX_ST6 v_st
#endif
#endif
#ifdef TEX7_KIND
#if TEX7_KIND == TEX_UDIM
layout(binding = 11) uniform sampler2DArray u_tex7;
#else
layout(binding = 11) uniform sampler2D u_tex7;
#endif
#ifdef TEX7_ST
#define TEX_ST7 HDFX_PV(TEX7_ST).xy
#else
#define TEX_ST7 v_st
#endif
#endif

// A slot's st transform (UsdTransform2d, or a constant st folded in by the block).
mat2 slot_matrix(TextureSlot slot) { return mat2(slot.xf0.x, slot.xf1.x, slot.xf0.y, slot.xf1.y); }

// UsdUVTexture: texel * scale + bias, or the authored fallback as it stands where the file
// could not be read (the spec: "fallback value used when texture can not be read"; Storm
// passes the fallback through scale and bias too, hdfx does not). Wrapping (black, clamp, repeat,
// mirror) is the bound sampler object's hardware wrap mode (black = clamp-to-border with a
// transparent black border), so filtering and mip selection stay right at the edges.
vec4 sample_slot(sampler2D s, TextureSlot slot, vec2 st) {
    mat2 m = slot_matrix(slot);
    vec2 uv = m * st + vec2(slot.xf0.z, slot.xf1.z);
    // Derivatives of the interpolated st, mapped by the UsdTransform2d matrix: never of
    // values loaded from the material buffer, which helper invocations outside the
    // triangle do not load (llvmpipe masks their memory reads), so their uv is garbage.
    vec4 texel = textureGrad(s, uv, m * dFdx(st), m * dFdy(st));
    return slot.mode.z != 0 ? slot.fallback : texel * slot.scale + slot.bias;
}

// The array layer of the UDIM tile holding uv (tile 1001 + u + 10 v, u and v in 0..9): the
// number of present tiles below it; -1 outside every present tile.
int udim_layer(uvec4 mask, vec2 uv) {
    ivec2 tile = ivec2(floor(uv));
    if (any(lessThan(tile, ivec2(0))) || any(greaterThan(tile, ivec2(9)))) return -1;
    int t = tile.x + 10 * tile.y;
    int w = t >> 5;
    uint bit = 1u << uint(t & 31);
    uint word = w == 0 ? mask.x : (w == 1 ? mask.y : (w == 2 ? mask.z : mask.w));
    if ((word & bit) == 0u) return -1;
    return bitCount(word & (bit - 1u)) + (w > 0 ? bitCount(mask.x) : 0)
        + (w > 1 ? bitCount(mask.y) : 0) + (w > 2 ? bitCount(mask.z) : 0);
}

// A UDIM slot: the tile's layer at the coordinate inside the tile (clamp-to-edge, as Storm:
// filtering never bleeds into a neighbouring tile), mip-mapped per layer with the
// derivatives of the continuous st; st outside every present tile gives the fallback (as
// authored, like a file that cannot be read).
vec4 sample_slot(sampler2DArray s, TextureSlot slot, vec2 st) {
    mat2 m = slot_matrix(slot);
    vec2 uv = m * st + vec2(slot.xf0.z, slot.xf1.z);
    int layer = udim_layer(slot.udim, uv);
    vec4 texel = textureGrad(s, vec3(fract(uv), float(max(layer, 0))), m * dFdx(st),
                             m * dFdy(st));
    return (slot.mode.z != 0 || layer < 0) ? slot.fallback : texel * slot.scale + slot.bias;
}

// Texture slot K (a literal or a define) sampled at its own coordinate set.
#define TEX(K) sample_slot(HDFX_CAT(u_tex, K), materials[v_material].tex[K], HDFX_CAT(TEX_ST, K))

vec3 pick3(vec4 t, int ch) { return ch >= 4 ? t.rgb : vec3(t[min(ch, 3)]); }
float pick1(vec4 t, int ch) { return t[min(ch, 3)]; }
