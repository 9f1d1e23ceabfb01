// The colour pass for display-referred 8-bit files: premultiplied linear Rec.709 ->
// straight alpha, then the piecewise sRGB transfer (DISPLAY_SRGB) or a plain clip
// (colorCorrectionMode disabled). The UNORM target rounds to the nearest code value.
// OpenColorIO transforms run on the CPU (hdfx.output.color) and never come here.
uniform sampler2D u_color;
layout(location = 0) out vec4 o_display;

vec3 srgb_encode(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    vec3 lo = c * 12.92;
    vec3 hi = 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055;
    return mix(hi, lo, lessThanEqual(c, vec3(0.0031308)));
}

void main() {
    vec4 c = texelFetch(u_color, ivec2(gl_FragCoord.xy), 0);
    c = mix(c, vec4(0.0), isnan(c));
    float a = clamp(c.a, 0.0, 1.0);
    vec3 rgb = a > 0.0 ? c.rgb / a : c.rgb;
#ifdef DISPLAY_SRGB
    rgb = srgb_encode(rgb);
#else
    rgb = clamp(rgb, 0.0, 1.0);
#endif
    o_display = vec4(rgb, a);
}
