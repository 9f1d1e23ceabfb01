// The UsdPreviewSurface BRDF (spec v2.5/2.6) with the robust forms of shared/NUMERICS.md.
// Model choices, shared with the numpy twin in materials/brdf.py (written separately, from
// the same spec and the same documented choices, and compared in tests):
//   alpha = max(roughness, 0.045)^2; GGX D with 1-(n.h)^2 computed as |n x h|^2;
//   height-correlated Smith visibility with n.v, n.l floored at 1e-4;
//   Schlick Fresnel with F90 = clamp(50 * max(F0), 0, 1);
//   diffuse = Lambert * (1 - F); clearcoat: white GGX lobe, base scaled by (1 - cc * F_cc).
const float PI = 3.14159265358979;
const float ROUGHNESS_FLOOR = 0.045;
const float NOV_FLOOR = 1e-4;

struct Surface {
    vec3 diffuse;          // diffuse albedo, already (1 - metallic) scaled
    vec3 f0;
    vec3 f90;
    float alpha;
    float clearcoat;
    float cc_alpha;
    float cc_f0;
    float cc_f90;
};

float pow5(float x) { float x2 = x * x; return x2 * x2 * x; }

float f0_from_ior(float ior) {
    ior = isnan(ior) ? 1.5 : clamp(ior, 1e-3, 1e6);
    float r = (1.0 - ior) / (1.0 + ior);
    return r * r;
}

float f90_from_f0(vec3 f0) {
    return clamp(50.0 * max(f0.r, max(f0.g, f0.b)), 0.0, 1.0);
}

float ggx_d(vec3 n, vec3 h, float alpha) {
    float n_dot_h = max(dot(n, h), 0.0);
    vec3 nxh = cross(n, h);
    float a2 = alpha * alpha;
    float d = n_dot_h * n_dot_h * a2 + dot(nxh, nxh);
    return a2 / (PI * d * d + 1e-30);
}

float smith_visibility(float n_dot_v, float n_dot_l, float alpha) {
    float a2 = alpha * alpha;
    n_dot_v = max(n_dot_v, NOV_FLOOR);
    n_dot_l = max(n_dot_l, NOV_FLOOR);
    float gv = n_dot_l * sqrt(n_dot_v * n_dot_v * (1.0 - a2) + a2);
    float gl = n_dot_v * sqrt(n_dot_l * n_dot_l * (1.0 - a2) + a2);
    return 0.5 / max(gv + gl, 1e-12);
}

vec3 fresnel(vec3 f0, vec3 f90, float v_dot_h) {
    return f0 + (f90 - f0) * pow5(clamp(1.0 - v_dot_h, 0.0, 1.0));
}

Surface make_surface(vec3 diffuse_color, bool specular_workflow, vec3 specular_color,
                     float metallic, float roughness, float clearcoat,
                     float clearcoat_roughness, float ior) {
    Surface s;
    roughness = clamp(isnan(roughness) ? 0.5 : roughness, 0.0, 1.0);
    metallic = clamp(isnan(metallic) ? 0.0 : metallic, 0.0, 1.0);
    diffuse_color = max(diffuse_color, vec3(0.0));
    float f0_d = f0_from_ior(ior);
    if (specular_workflow) {
        s.f0 = clamp(specular_color, 0.0, 1.0);
        s.f90 = vec3(f90_from_f0(s.f0));
        s.diffuse = diffuse_color;
    } else {
        float f90_d = f90_from_f0(vec3(f0_d));
        s.f0 = mix(vec3(f0_d), diffuse_color, metallic);
        s.f90 = mix(vec3(f90_d), diffuse_color, metallic);
        s.diffuse = diffuse_color * (1.0 - metallic);
    }
    float r = max(roughness, ROUGHNESS_FLOOR);
    s.alpha = r * r;
    s.clearcoat = clamp(isnan(clearcoat) ? 0.0 : clearcoat, 0.0, 1.0);
    float rc = max(clamp(clearcoat_roughness, 0.0, 1.0), ROUGHNESS_FLOOR);
    s.cc_alpha = rc * rc;
    s.cc_f0 = f0_d;
    s.cc_f90 = f90_from_f0(vec3(f0_d));
    return s;
}

// The diffuse lobe alone, for a light whose diffuse and specular directions differ (sphere
// lights: the centre for diffuse, the representative point for specular).
vec3 brdf_diffuse(Surface s, vec3 n, vec3 v, vec3 l) {
    if (dot(n, l) <= 0.0 || dot(n, v) <= 0.0) return vec3(0.0);
    vec3 h = v + l;
    float hl = dot(h, h);
    h = hl > 1e-20 ? h * inversesqrt(hl) : n;
    float v_dot_h = clamp(dot(v, h), 0.0, 1.0);
    vec3 f = s.diffuse * (1.0 / PI) * (vec3(1.0) - fresnel(s.f0, s.f90, v_dot_h));
#ifdef HAS_CLEARCOAT
    float f_cc = s.cc_f0 + (s.cc_f90 - s.cc_f0) * pow5(clamp(1.0 - v_dot_h, 0.0, 1.0));
    f *= 1.0 - s.clearcoat * f_cc;
#endif
    return f;
}

// f(v, l): the BRDF value (no cosine), split into diffuse and specular parts so lights can
// scale them separately (UsdLux diffuse / specular multipliers).
void brdf(Surface s, vec3 n, vec3 v, vec3 l, out vec3 f_diffuse, out vec3 f_specular) {
    float n_dot_l = dot(n, l);
    float n_dot_v = dot(n, v);
    f_diffuse = vec3(0.0);
    f_specular = vec3(0.0);
    if (n_dot_l <= 0.0 || n_dot_v <= 0.0) return;
    vec3 h = v + l;
    float hl = dot(h, h);
    h = hl > 1e-20 ? h * inversesqrt(hl) : n;
    float v_dot_h = clamp(dot(v, h), 0.0, 1.0);
    vec3 F = fresnel(s.f0, s.f90, v_dot_h);
    f_diffuse = s.diffuse * (1.0 / PI) * (vec3(1.0) - F);
    f_specular = F * (ggx_d(n, h, s.alpha) * smith_visibility(n_dot_v, n_dot_l, s.alpha));
#ifdef HAS_CLEARCOAT
    float f_cc = s.cc_f0 + (s.cc_f90 - s.cc_f0) * pow5(clamp(1.0 - v_dot_h, 0.0, 1.0));
    float base = 1.0 - s.clearcoat * f_cc;
    f_diffuse *= base;
    f_specular = f_specular * base + vec3(s.clearcoat * f_cc * ggx_d(n, h, s.cc_alpha)
                 * smith_visibility(n_dot_v, n_dot_l, s.cc_alpha));
#endif
}
