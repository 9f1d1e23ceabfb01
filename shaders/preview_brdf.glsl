// The UsdPreviewSurface BRDF (spec v2.5/2.6) with the robust forms of shared/NUMERICS.md.
// Model choices, shared with the numpy twin in materials/brdf.py (written separately, from
// the same spec and the same documented choices, and compared in tests):
//   alpha = max(roughness, 0.045)^2; GGX D with 1-(n.h)^2 computed as |n x h|^2;
//   height-correlated Smith visibility with n.v, n.l floored at 1e-4;
//   Schlick Fresnel with F90 = clamp(50 * max(F0), 0, 1);
//   diffuse = Lambert * T(n.v) T(n.l) / T_avg with T(mu) = (1 - F_t(mu)) (1 - cc F_cc(mu)),
//   F_t the dielectric interface over the diffuse body (Fresnel-coupled Lambert, Shirley et
//   al. 1997, renormalised by its hemispherical mean so a smooth white furnace is 1);
//   clearcoat: a white GGX lobe; the base specular scaled by (1 - cc F_cc(n.v))(1 - cc F_cc(n.l)).
const float PI = 3.14159265358979;
const float ROUGHNESS_FLOOR = 0.045;
const float NOV_FLOOR = 1e-4;

struct Surface {
    vec3 diffuse;          // diffuse albedo, already (1 - metallic) scaled
    vec3 f0;
    vec3 f90;
    vec3 f0_t;             // the interface the diffuse light crosses (dielectric)
    vec3 f90_t;
    vec3 t_avg;            // hemispherical mean of T, for the diffuse renormalisation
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
    float f90_d = f90_from_f0(vec3(f0_d));
    if (specular_workflow) {
        s.f0 = clamp(specular_color, 0.0, 1.0);
        s.f90 = vec3(f90_from_f0(s.f0));
        s.diffuse = diffuse_color;
        s.f0_t = s.f0;
        s.f90_t = s.f90;
    } else {
        vec3 dc = min(diffuse_color, vec3(1.0));
        s.f0 = mix(vec3(f0_d), dc, metallic);
        s.f90 = mix(vec3(f90_d), dc, metallic);
        s.diffuse = diffuse_color * (1.0 - metallic);
        s.f0_t = vec3(f0_d);
        s.f90_t = vec3(f90_d);
    }
    float r = max(roughness, ROUGHNESS_FLOOR);
    s.alpha = r * r;
    s.clearcoat = clamp(isnan(clearcoat) ? 0.0 : clearcoat, 0.0, 1.0);
    float rc = max(clamp(clearcoat_roughness, 0.0, 1.0), ROUGHNESS_FLOOR);
    s.cc_alpha = rc * rc;
    s.cc_f0 = f0_d;
    s.cc_f90 = f90_d;
    // Mean of T over the cosine-weighted hemisphere, in closed form with x = 1 - mu:
    // T = (a0 - a1 x^5)(b0 - b1 x^5), 2 int x^5 mu dmu = 1/21, 2 int x^10 mu dmu = 1/66.
    vec3 a0 = vec3(1.0) - s.f0_t, a1 = s.f90_t - s.f0_t;
#ifdef HAS_CLEARCOAT
    float b0 = 1.0 - s.clearcoat * s.cc_f0, b1 = s.clearcoat * (s.cc_f90 - s.cc_f0);
#else
    float b0 = 1.0, b1 = 0.0;
#endif
    s.t_avg = a0 * b0 - (a0 * b1 + a1 * b0) / 21.0 + a1 * b1 / 66.0;
    return s;
}

float coat_transmission(Surface s, float mu) {
#ifdef HAS_CLEARCOAT
    return 1.0 - s.clearcoat * (s.cc_f0 + (s.cc_f90 - s.cc_f0) * pow5(clamp(1.0 - mu, 0.0, 1.0)));
#else
    return 1.0;
#endif
}

// The diffuse lobe alone (no cosine), for a light whose diffuse and specular directions
// differ (sphere lights: the centre for diffuse, the representative point for specular).
vec3 brdf_diffuse(Surface s, vec3 n, vec3 v, vec3 l) {
    float n_dot_l = dot(n, l);
    float n_dot_v = dot(n, v);
    if (n_dot_l <= 0.0 || n_dot_v <= 0.0) return vec3(0.0);
    vec3 t_v = (vec3(1.0) - fresnel(s.f0_t, s.f90_t, clamp(n_dot_v, 0.0, 1.0)))
               * coat_transmission(s, n_dot_v);
    vec3 t_l = (vec3(1.0) - fresnel(s.f0_t, s.f90_t, clamp(n_dot_l, 0.0, 1.0)))
               * coat_transmission(s, n_dot_l);
    vec3 t_avg = max(s.t_avg, vec3(1e-12));
    return s.diffuse * (1.0 / PI) * t_v * t_l / t_avg;
}


// The specular lobes towards an area light's representative point (Karis 2013): each lobe's
// energy scaled by k^2 mix(n.v, 1, k), k = alpha / alpha', alpha' = min(alpha + widen, 1), the
// lobe widened by the light's angular size - the base lobe with its roughness, the clearcoat with its own (a
// smooth coat under a large light would otherwise keep its narrow lobe's peak over the whole
// reflected disc of the light: orders of magnitude too bright).
//
// Karis's factor alone over-counts by 1 / n.v once the light is much wider than the lobe: the
// lobe's peak D(n) = 1 / (pi alpha^2) over the widened solid angle gives L F / n.v where the
// mirror limit is L F (measured against the reference: 1.41 / 1.99 / 3.86 at 45 / 60 / 75
// degrees). So the factor also blends from 1 (a point-like light, k = 1) to n.v (k -> 0).
float widened_norm(float alpha, float widen, float n_dot_v) {
    float k = alpha / max(clamp(alpha + widen, 0.0, 1.0), 1e-6);
    return k * k * mix(clamp(n_dot_v, 0.0, 1.0), 1.0, k);
}

vec3 brdf_specular_area(Surface s, vec3 n, vec3 v, vec3 l, float widen) {
    float n_dot_l = dot(n, l);
    float n_dot_v = dot(n, v);
    if (n_dot_l <= 0.0 || n_dot_v <= 0.0) return vec3(0.0);
    vec3 h = v + l;
    float hl = dot(h, h);
    h = hl > 1e-20 ? h * inversesqrt(hl) : n;
    float v_dot_h = clamp(dot(v, h), 0.0, 1.0);
    vec3 f_specular = fresnel(s.f0, s.f90, v_dot_h)
        * (ggx_d(n, h, s.alpha) * smith_visibility(n_dot_v, n_dot_l, s.alpha)
           * widened_norm(s.alpha, widen, n_dot_v));
#ifdef HAS_CLEARCOAT
    f_specular *= coat_transmission(s, n_dot_v) * coat_transmission(s, n_dot_l);
    float f_cc = s.cc_f0 + (s.cc_f90 - s.cc_f0) * pow5(1.0 - v_dot_h);
    f_specular += vec3(s.clearcoat * f_cc * ggx_d(n, h, s.cc_alpha)
                       * smith_visibility(n_dot_v, n_dot_l, s.cc_alpha)
                       * widened_norm(s.cc_alpha, widen, n_dot_v));
#endif
    return f_specular;
}

// f(v, l): the BRDF value (no cosine), split into diffuse and specular parts so lights can
// scale them separately (UsdLux diffuse / specular multipliers).
void brdf(Surface s, vec3 n, vec3 v, vec3 l, out vec3 f_diffuse, out vec3 f_specular) {
    f_diffuse = brdf_diffuse(s, n, v, l);
    f_specular = brdf_specular_area(s, n, v, l, 0.0);     // no widening: the plain lobes
}
