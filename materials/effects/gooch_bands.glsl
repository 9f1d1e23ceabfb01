// An example external effect for hdfx: Gooch warm/cool tone shading in bands, driven by the
// summed irradiance of every light in the scene (one pass, all lights). Bind it with a
// sourceAsset shader:
//     uniform token info:implementationSource = "sourceAsset"
//     asset info:glslfx:sourceAsset = @effects/gooch_bands.glsl@
//     color3f inputs:warmColor = (0.9, 0.55, 0.2)
//     color3f inputs:coolColor = (0.1, 0.2, 0.55)
//     float inputs:bands = 4
//     float inputs:scale = 1
#ifndef PARAM_warmColor
#define PARAM_warmColor 15
#endif
#ifndef PARAM_coolColor
#define PARAM_coolColor 15
#endif
#ifndef PARAM_bands
#define PARAM_bands 15
#endif
#ifndef PARAM_scale
#define PARAM_scale 15
#endif

vec4 hdfx_effect(EffectInput e) {
    vec3 warm = hdfx_param(PARAM_warmColor).rgb;
    vec3 cool = hdfx_param(PARAM_coolColor).rgb;
    float bands = max(hdfx_param(PARAM_bands).x, 1.0);
    float scale = hdfx_param(PARAM_scale).x;
    vec3 E = hdfx_irradiance(e.position, e.normal);
    float lum = dot(E, vec3(0.2126, 0.7152, 0.0722)) / PI;     // white Lambert radiance
    float t = clamp(floor(lum * scale * bands + 0.5) / bands, 0.0, 1.0);
    return vec4(mix(cool, warm, t) * max(lum, 0.05), 1.0);
}
