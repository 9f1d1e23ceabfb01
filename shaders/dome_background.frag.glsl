// The visible dome behind the scene (delegate/passes/dome_pass.py): the view ray through
// this pixel, turned into the dome's map frame, reads mip 0 of the prefiltered lat-long
// (the same mapping as lights.glsl dome_latlong_uv); composited under the image by blending.
in vec2 v_uv;
uniform mat4 u_inv_view_proj;       // inverse of (GL projection x view)
uniform vec3 u_uniform;             // the dome's uniform radiance
uniform float u_exposure;
#ifdef DOME_TEXTURE
uniform mat3 u_to_map;              // world -> the map frame
uniform vec3 u_scale;               // the textured dome's intensity x exposure x colour
layout(binding = 1) uniform sampler2D u_dome_env;
const float PI = 3.14159265358979;
#endif
layout(location = 0) out vec4 o_color;

void main() {
    vec3 c = u_uniform;
#ifdef DOME_TEXTURE
    vec2 ndc = v_uv * 2.0 - 1.0;
    vec4 a = u_inv_view_proj * vec4(ndc, -1.0, 1.0);
    vec4 b = u_inv_view_proj * vec4(ndc, 1.0, 1.0);
    vec3 d = b.xyz / b.w - a.xyz / a.w;
    float len2 = dot(d, d);
    d = len2 > 1e-30 ? d * inversesqrt(len2) : vec3(0.0, 0.0, -1.0);
    vec3 m = u_to_map * d;
    float lon = (abs(m.x) + abs(m.z)) > 1e-12 ? atan(m.x, m.z) : 0.0;
    float lat = asin(clamp(m.y, -1.0, 1.0));
    vec2 uv = vec2(0.5 - lon * (0.5 / PI), 0.5 + lat / PI);
    c += textureLod(u_dome_env, uv, 0.0).rgb * u_scale;
#endif
    c = max(c * u_exposure, vec3(0.0));
    o_color = vec4(min(c, vec3(65000.0)), 1.0);
}
