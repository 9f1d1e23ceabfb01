// Material constants (std430, binding 1): one block per material, indexed by the instance's
// material slot, so materials that share a program differ only in data (a value change never
// recompiles). Texture parameters live here too, so a texture swap never recompiles either.
#ifndef MAX_TEXTURES
#define MAX_TEXTURES 8
#endif
#define SRC_CONST 0
#define SRC_TEX 1
#define SRC_COLOR 2      // the displayColor primvar (vertex attribute a_color.rgb)
#define SRC_OPACITY 3    // the displayOpacity primvar (a_color.a)


struct TextureSlot {
    vec4 scale;
    vec4 bias;
    vec4 fallback;
    vec4 xf0;            // st' = (xf0.x * s + xf0.y * t + xf0.z, xf1.x * s + xf1.y * t + xf1.z)
    vec4 xf1;
    ivec4 mode;          // z: 1 = the file failed, use the fallback (x, y: wrap, for reference)
};

struct Material {
    vec4 diffuse_opacity;        // diffuseColor, opacity
    vec4 emissive_occlusion;     // emissiveColor, occlusion
    vec4 specular_workflow;      // specularColor, useSpecularWorkflow
    vec4 params0;                // metallic, roughness, clearcoat, clearcoatRoughness
    vec4 params1;                // ior, opacityThreshold, opacityMode presence (1) or not
    vec4 normal;                 // the constant tangent-space normal
    TextureSlot tex[MAX_TEXTURES];
};

layout(std430, binding = 1) readonly buffer Materials {
    Material materials[];
};

layout(binding = 4) uniform sampler2D u_tex[MAX_TEXTURES];

// UsdUVTexture: fallback, filter, then texel * scale + bias. Wrapping (black, clamp, repeat,
// mirror) is the bound sampler object's hardware wrap mode (black = clamp-to-border with a
// transparent black border), so filtering and mip selection stay right at the edges.
vec4 sample_slot(sampler2D s, TextureSlot slot, vec2 st) {
    mat2 m = mat2(slot.xf0.x, slot.xf1.x, slot.xf0.y, slot.xf1.y);
    vec2 uv = m * st + vec2(slot.xf0.z, slot.xf1.z);
    // Derivatives of the interpolated st, mapped by the UsdTransform2d matrix: never of
    // values loaded from the material buffer, which helper invocations outside the
    // triangle do not load (llvmpipe masks their memory reads), so their uv is garbage.
    vec4 texel = textureGrad(s, uv, m * dFdx(st), m * dFdy(st));
    vec4 t = slot.mode.z != 0 ? slot.fallback : texel;
    return t * slot.scale + slot.bias;
}

vec3 pick3(vec4 t, int ch) { return ch >= 4 ? t.rgb : vec3(t[min(ch, 3)]); }
float pick1(vec4 t, int ch) { return t[min(ch, 3)]; }
