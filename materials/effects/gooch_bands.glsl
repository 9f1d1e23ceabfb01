// An example external effect for hdfx: Gooch warm/cool tone shading in bands, driven by the
// summed irradiance of every light in the scene (the lighting library: one pass, all lights,
// shadows included), times a colour pattern projected onto the surface. Bind it with a
// sourceAsset shader:
//     uniform token info:implementationSource = "sourceAsset"
//     asset info:glslfx:sourceAsset = @effects/gooch_bands.glsl@
//     color3f inputs:warmColor = (0.9, 0.55, 0.2)
//     asset inputs:pattern = @textures/pattern.png@ (colorSpace = "sRGB")
//     float inputs:spin.timeSamples = {1: 0, 48: 40}
// The parameters (hdfx lists them with hdfx.materials.effect.effect_parameters):
// @param color3f warmColor = (0.9, 0.55, 0.2) range(0, 1): tone of the lit side
// @param color3f coolColor = (0.1, 0.2, 0.55) range(0, 1): tone of the unlit side
// @param float bands = 4 range(1, 16): number of tone bands
// @param float scale = 1 range(0, 4): irradiance scale before banding
// @param texture pattern = (1, 1, 1, 1): colour map multiplied into both tones
// @param float tiling = 1 range(0.1, 10): pattern repeats per scene unit
// @param float spin = 0 range(0, 360): rotation of the pattern about +Y, degrees (animate it)

vec4 hdfx_effect(EffectInput e) {
    vec3 warm = hdfx_param(PARAM_warmColor).rgb;
    vec3 cool = hdfx_param(PARAM_coolColor).rgb;
    float bands = max(hdfx_param(PARAM_bands).x, 1.0);
    float scale = hdfx_param(PARAM_scale).x;
    vec3 E = hdfx_irradiance(e.position, e.normal);
    float lum = dot(E, vec3(0.2126, 0.7152, 0.0722)) / PI;     // white Lambert radiance
    float t = clamp(floor(lum * scale * bands + 0.5) / bands, 0.0, 1.0);
    // The pattern, projected along Z after turning the world position by `spin` about +Y
    // (implicit prims carry no st; a planar projection has no seam).
    float a = radians(hdfx_param(PARAM_spin).x);
    vec3 p = vec3(cos(a) * e.position.x + sin(a) * e.position.z, e.position.y,
                  -sin(a) * e.position.x + cos(a) * e.position.z);
    vec3 pattern = hdfx_texture(TEXTURE_pattern, p.xy * hdfx_param(PARAM_tiling).x).rgb;
    return vec4(mix(cool, warm, t) * pattern * max(lum, 0.05), 1.0);
}
