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

#define WRAP_BLACK 0
#define WRAP_CLAMP 1
#define WRAP_REPEAT 2
#define WRAP_MIRROR 3

struct TextureSlot {
    vec4 scale;
    vec4 bias;
    vec4 fallback;
    vec4 xf0;            // st' = (xf0.x * s + xf0.y * t + xf0.z, xf1.x * s + xf1.y * t + xf1.z)
    vec4 xf1;
    ivec4 mode;          // x: wrapS, y: wrapT, z: 1 = the file failed, use the fallback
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

float wrap_coord(float x, int mode) {
    if (mode == WRAP_REPEAT) return fract(x);
    if (mode == WRAP_MIRROR) return 1.0 - abs(mod(x, 2.0) - 1.0);
    return clamp(x, 0.0, 1.0);
}

// UsdUVTexture: wrap, filter, fallback, then texel * scale + bias.
vec4 sample_slot(sampler2D s, TextureSlot slot, vec2 st) {
    vec2 uv = vec2(dot(slot.xf0.xyz, vec3(st, 1.0)), dot(slot.xf1.xyz, vec3(st, 1.0)));
    vec4 t;
    if (slot.mode.z != 0) {
        t = slot.fallback;
    } else {
        vec2 w = vec2(wrap_coord(uv.x, slot.mode.x), wrap_coord(uv.y, slot.mode.y));
        // Derivatives of the unwrapped coordinate: no mip seam where repeat/mirror fold.
        t = textureGrad(s, w, dFdx(uv), dFdy(uv));
        bool outside_s = slot.mode.x == WRAP_BLACK && (uv.x < 0.0 || uv.x > 1.0);
        bool outside_t = slot.mode.y == WRAP_BLACK && (uv.y < 0.0 || uv.y > 1.0);
        if (outside_s || outside_t) t = vec4(0.0);
    }
    return t * slot.scale + slot.bias;
}

vec3 pick3(vec4 t, int ch) { return ch >= 4 ? t.rgb : vec3(t[min(ch, 3)]); }
float pick1(vec4 t, int ch) { return t[min(ch, 3)]; }
