// Light constants and the light models of the single-pass effect. The CPU packs the lights
// (hdfx.passes.lighting) into fixed slots; which slots each light loop walks is data, the
// group table at the end of LightConstants (see surface_lighting.glsl), so light counts
// never reach the shader key.
// Units follow the UsdLux clarification proposal (as hdEmbree): radiance in nits, a
// normalized distant light's intensity is lux. numpy twins: materials/lights.py.
// The light records and LightConstants (declared once in delegate/lights/layout.py).
#include "light_records.glsl"

// Shadow maps (one shared atlas, PCF / PCSS, ShadowAPI distance and falloff).
#include "shadows.glsl"

#ifdef HAS_IES
// IES profiles (ShapingAPI shaping:ies:*): every IES-shaped sphere light's candela table,
// resampled (materials/lights.py ies_table), one band of IES_PHI_ROWS rows per sphere-light
// slot: columns theta in [0, pi] from the light's -Z (poles on the outer texel centres),
// rows phi in [0, 2 pi) from its +X towards +Y. Bilinear by hand with texelFetch: phi wraps
// inside the band, and no filter bleeds into a neighbouring light's band.
#ifndef IES_PHI_ROWS
#define IES_PHI_ROWS 32
#endif
layout(binding = 0) uniform sampler2D u_ies;

float ies_lookup(int band, float theta, float phi) {
    int n_theta = textureSize(u_ies, 0).x;
    float u = clamp(theta / PI, 0.0, 1.0) * float(n_theta - 1);
    int j0 = min(int(floor(u)), n_theta - 2);
    float fu = u - float(j0);
    float v = mod(phi, 2.0 * PI) / (2.0 * PI) * float(IES_PHI_ROWS);
    float fv = v - floor(v);
    int i0 = int(floor(v)) % IES_PHI_ROWS;
    int i1 = (i0 + 1) % IES_PHI_ROWS;
    int r0 = band * IES_PHI_ROWS + i0, r1 = band * IES_PHI_ROWS + i1;
    float a = mix(texelFetch(u_ies, ivec2(j0, r0), 0).r, texelFetch(u_ies, ivec2(j0 + 1, r0), 0).r,
                  fu);
    float b = mix(texelFetch(u_ies, ivec2(j0, r1), 0).r, texelFetch(u_ies, ivec2(j0 + 1, r1), 0).r,
                  fu);
    return mix(a, b, fv);
}

// UsdLux angleScale: > 0 scales theta about the nadir, < 0 about the zenith; clamped.
float ies_angle(float theta, float s) {
    if (s > 0.0) theta = theta / s;
    else if (s < 0.0) theta = (theta - PI) / -s + PI;
    return clamp(theta, 0.0, PI);
}

// The profile's value towards the unit direction from_light (from the light's origin), in
// the light frame (emission axis -Z = axis, +X = x); code +-(band + 1), negative: mirrored.
float ies_in_frame(float code, vec3 axis, vec3 x, float angle_scale, vec3 from_light) {
    int band = int(abs(code) + 0.5) - 1;
    vec3 y = cross(-axis, x) * sign(code);      // +Y = +Z x +X; negative: a mirrored frame
    float theta = acos(clamp(dot(from_light, axis), -1.0, 1.0));
    float dx = dot(from_light, x), dy = dot(from_light, y);
    float phi = abs(dx) + abs(dy) > 1e-12 ? atan(dy, dx) : 0.0;   // atan(0, 0) on the axis
    return ies_lookup(band, ies_angle(theta, angle_scale), phi);
}

float sphere_ies(SphereLight light, vec3 from_light) {
    return ies_in_frame(light.focus_tint.w, light.axis.xyz, light.ies.xyz, light.ies.w,
                        from_light);
}
#endif

// ShapingAPI cone and focus towards the unit direction from_light (from the light's origin):
// the cone cuts emission beyond coneAngle off the axis (the light's -Z) with a smooth edge
// over the outer softness fraction (cone.x = cos(coneAngle), cone.y = cos(coneAngle (1 -
// softness))); focus (cone.z) tints off-axis emission: mix(focusTint, 1, cos^focus). One
// model for sphere, rect, disk and cylinder lights (delegate/reference/emitters.py _cone).
vec3 cone_focus(vec3 axis, vec3 cone, vec3 tint, vec3 from_light) {
    float c = dot(axis, from_light);
    float k = cone.y > cone.x + 1e-6 ? smoothstep(cone.x, cone.y, c)
                                     : (c >= cone.x ? 1.0 : 0.0);
    vec3 focus = cone.z > 0.0 ? mix(tint, vec3(1.0), pow(max(c, 0.0), cone.z)) : vec3(1.0);
    return k * focus;
}

// ShapingAPI on a sphere light: cone_focus; an IES profile scales by its candela value
// towards the point (towards the centre, for a sphere of radius > 0).
vec3 sphere_shaping(SphereLight light, vec3 from_light) {
    vec3 shaped = vec3(1.0);
#ifdef HAS_IES
    if (light.focus_tint.w != 0.0) shaped *= sphere_ies(light, from_light);
#endif
    if (light.axis.w < 0.5) return shaped;
    return shaped * cone_focus(light.axis.xyz, light.cone.xyz, light.focus_tint.rgb,
                               from_light);
}

#ifdef HAS_AREA_SHAPING
// ShapingAPI on a rect, disk or cylinder light: cone_focus towards p from the light's origin
// (its centre), not integrated over the emitter - as the IES profile below, and as the
// reference renderer for rect and disk lights; it scales the radiance of both lobes.
vec3 area_shaping(RectLight light, vec3 p) {
    if (light.cone.w < 0.5) return vec3(1.0);
    vec3 d = safe_normalize(p - light.centre.xyz, light.emit.xyz);
    return cone_focus(light.emit.xyz, light.cone.xyz, light.focus_tint.rgb, d);
}
#endif

#ifdef HAS_IES
// An IES-shaped rect, disk or cylinder light: the profile towards p from the light's origin
// (its centre), not integrated over the emitter - the approximation Karma's and RenderMan's
// previews make; exact far from the light. It scales the radiance of both lobes.
// numpy twin: materials/lights.py ies_factor_table (the same one as for sphere lights).
float area_ies(RectLight light, vec3 p) {
    if (light.ies_axis.w == 0.0) return 1.0;
    vec3 d = safe_normalize(p - light.centre.xyz, light.ies_axis.xyz);
    return ies_in_frame(light.ies_axis.w, light.ies_axis.xyz, light.ies.xyz, light.ies.w, d);
}
#endif

// What an area light's IES profile and ShapingAPI make of its radiance towards p (1 when
// neither is compiled in): eval_rect, eval_disk and eval_cylinder all start with it.
vec3 area_profile(RectLight light, vec3 p) {
    vec3 f = vec3(1.0);
#ifdef HAS_IES
    f *= area_ies(light, p);
#endif
#ifdef HAS_AREA_SHAPING
    f *= area_shaping(light, p);
#endif
    return f;
}

#ifdef HAS_RECT_TEXTURE
// RectLight textures, one layer per rect-light slot (texture.w - 1), resampled to one size.
layout(binding = 2) uniform sampler2DArray u_rect_tex;
#endif




// Split-sum table of the specular lobe under uniform light (materials/dfg.py, computed by
// the numpy BRDF): (A, B) with E_spec = F0 A + F90 B, rows roughness, columns n.v.
layout(binding = 3) uniform sampler2D u_dfg;

vec2 dfg_lookup(float n_dot_v, float roughness) {
    // Texel i holds mu, r = (i + 0.5) / size, exactly where GL puts texel centres: the
    // coordinates are the values themselves (clamp-to-edge beyond the outer centres).
#ifdef DFG_ANALYTIC
    // Karis 2014's closed-form fit (materials/dfg.py analytic): no table lookup.
    float mu = clamp(n_dot_v, 0.0, 1.0);
    vec4 r = clamp(roughness, 0.0, 1.0) * vec4(-1.0, -0.0275, -0.572, 0.022)
           + vec4(1.0, 0.0425, 1.04, -0.04);
    float a004 = min(r.x * r.x, exp2(-9.28 * mu)) * r.x + r.y;
    return vec2(-1.04, 1.04) * a004 + r.zw;
#else
    return texture(u_dfg, vec2(clamp(n_dot_v, 0.0, 1.0), clamp(roughness, 0.0, 1.0))).rg;
#endif
}

#ifdef HAS_DOME_TEXTURE
// The textured dome (materials/environment.py is the numpy twin): a lat-long mip chain of
// GGX-prefiltered radiance, mip k of perceptual roughness k / last mip, repeat in u, clamp
// in v; directions are turned into the map frame first.
layout(binding = 1) uniform sampler2D u_dome_env;

vec3 dome_to_map(vec3 d) {
    return vec3(dot(u_dome_to_map[0].xyz, d), dot(u_dome_to_map[1].xyz, d),
                dot(u_dome_to_map[2].xyz, d));
}

// OpenEXR lat-long: u = 0.5 - lon / 2 pi with lon = atan(x, z), t = 0.5 + lat / pi (row 0
// the bottom); atan(0, 0) at the poles is undefined in GLSL: longitude 0 there.
vec2 dome_latlong_uv(vec3 m) {
    float lon = (abs(m.x) + abs(m.z)) > 1e-12 ? atan(m.x, m.z) : 0.0;
    float lat = asin(clamp(m.y, -1.0, 1.0));
    return vec2(0.5 - lon * (0.5 / PI), 0.5 + lat / PI);
}

// Irradiance at world normal n from the SH9 (materials/environment.py sh_basis order),
// clamped at 0 (the order-2 truncation rings slightly negative opposite a bright sun).
vec3 dome_sh_irradiance(vec3 n) {
    vec3 m = dome_to_map(n);
    vec3 e = u_dome_sh[0].rgb * 0.282095
           + u_dome_sh[1].rgb * (0.488603 * m.y) + u_dome_sh[2].rgb * (0.488603 * m.z)
           + u_dome_sh[3].rgb * (0.488603 * m.x)
           + u_dome_sh[4].rgb * (1.092548 * m.x * m.y) + u_dome_sh[5].rgb * (1.092548 * m.y * m.z)
           + u_dome_sh[6].rgb * (0.315392 * (3.0 * m.z * m.z - 1.0))
           + u_dome_sh[7].rgb * (1.092548 * m.x * m.z)
           + u_dome_sh[8].rgb * (0.546274 * (m.x * m.x - m.y * m.y));
    return max(e, vec3(0.0)) * u_dome_scale.rgb;
}

// One mip, continuous over the poles: beyond the outer rows' centres the clamped lookup
// blends into the mean of that outer row (u_dome_poles, the same from every longitude);
// materials/environment.py _Pyramid._polar is the twin. One texture lookup: llvmpipe runs
// both sides of a branch, so a conditional ring of extra lookups would cost every fragment.
vec3 dome_level(int k, vec2 uv) {
    vec3 c = textureLod(u_dome_env, uv, float(k)).rgb;
    float edge = 0.5 / float(textureSize(u_dome_env, k).y);
    float over = clamp(max(uv.y - (1.0 - edge), edge - uv.y) / edge, 0.0, 1.0);
    vec3 pole = u_dome_poles[2 * min(k, MAX_DOME_LEVELS - 1) + (uv.y > 0.5 ? 1 : 0)].rgb;
    return mix(c, pole, over);
}

vec3 dome_prefiltered(vec3 r, float roughness) {
    float lod = clamp(roughness, 0.0, 1.0) * u_dome_params.z;
    int k0 = min(int(floor(lod)), int(u_dome_params.z));
    int k1 = min(k0 + 1, int(u_dome_params.z));
    vec2 uv = dome_latlong_uv(dome_to_map(r));
    return mix(dome_level(k0, uv), dome_level(k1, uv), lod - float(k0)) * u_dome_scale.rgb;
}
#endif

// The dome: irradiance E(n) (pi L for the uniform part, SH9 for a map) and prefiltered
// radiance P(r) (L, or the map's mip at the roughness). Diffuse d * T(n.v) * E / pi (the
// Fresnel-coupled Lambert integrates to that, since T_avg is T's cosine-weighted mean);
// specular (F0 A + F90 B) P from the split-sum table plus the multiple-scattering
// compensation of Fdez-Aguera 2019, E_ss F_avg E_ms / (1 - F_avg E_ms) * E / pi (numpy twin:
// materials/environment.py split_sum); clearcoat likewise on top.
void dome_response(Surface s, vec3 n, vec3 v, float roughness, float cc_roughness, vec3 L,
                   out vec3 d, out vec3 sp) {
    float nv = clamp(dot(n, v), 1e-4, 1.0);
    roughness = clamp(isnan(roughness) ? 0.5 : roughness, 0.0, 1.0);
    vec3 e_pi = L;               // E / pi
    vec3 p_spec = L;
    vec3 p_coat = L;
#ifdef HAS_DOME_TEXTURE
    vec3 r = reflect(-v, n);
    // Towards n as the lobe widens (Frostbite's dominant direction, alpha as roughness).
    float smooth_ = 1.0 - s.alpha;
    vec3 rd = safe_normalize(mix(n, r, smooth_ * (sqrt(smooth_) + s.alpha)), n);
    e_pi += dome_sh_irradiance(n) * (1.0 / PI);
    p_spec += dome_prefiltered(rd, roughness);
#ifdef HAS_CLEARCOAT
    p_coat += dome_prefiltered(r, clamp(cc_roughness, 0.0, 1.0));
#endif
#endif
    vec3 t_v = (vec3(1.0) - fresnel(s.f0_t, s.f90_t, nv)) * coat_transmission(s, nv);
    d = s.diffuse * t_v * e_pi;
    vec2 ab = dfg_lookup(nv, roughness);
    vec3 e_ss = s.f0 * ab.x + s.f90 * ab.y;
    float e_ms = 1.0 - (ab.x + ab.y);
    vec3 f_avg = s.f0 + (s.f90 - s.f0) * (1.0 / 21.0);
    vec3 ms = e_ss * f_avg * e_ms / max(vec3(1.0) - f_avg * e_ms, vec3(1e-4));
    sp = e_ss * p_spec + ms * e_pi;
#ifdef HAS_CLEARCOAT
    float ct = coat_transmission(s, nv);
    vec2 abc = dfg_lookup(nv, cc_roughness);
    sp = sp * ct * ct + s.clearcoat * (s.cc_f0 * abc.x + s.cc_f90 * abc.y) * p_coat;
#endif
}


// Area-light specular (RenderSettings.area_specular): AREA_SPECULAR_LTC integrates each GGX
// lobe over a rect, disk or cylinder light's polygon with linearly transformed cosines (the
// eval_*_ltc functions below; LightHit.e_specular is then the light's radiance alone), and
// SPHERE_SPECULAR_LTC ("ltc") over a sphere light's silhouette too; otherwise the
// representative point (Karis 2013; e_specular = radiance x form factor).
#ifdef AREA_SPECULAR_LTC
#define AREA_SPEC_FF(ff) 1.0
#else
#define AREA_SPEC_FF(ff) (ff)
#endif

// Illuminance factor of a sphere of angular radius sigma (sin^2 sigma = r^2/d^2) seen at
// elevation cos_theta above the horizon, for a Lambertian receiver: pi sin^2(sigma) cos(theta)
// while the sphere is wholly above the horizon, and the exact partial form factor while it
// crosses it (Lagarde & de Rousiers 2014, "Moving Frostbite to PBR", sphere lights).
float sphere_form_factor(float cos_theta, float sin_sigma_sq) {
    sin_sigma_sq = clamp(sin_sigma_sq, 1e-12, 1.0);
    if (cos_theta * cos_theta > sin_sigma_sq) {
        return PI * sin_sigma_sq * max(cos_theta, 0.0);
    }
    float sin_theta = sqrt(max(1.0 - cos_theta * cos_theta, 0.0));
    float x = sqrt(max(1.0 / sin_sigma_sq - 1.0, 0.0));
    float y = sin_theta > 1e-7 ? clamp(-x * cos_theta / sin_theta, -1.0, 1.0) : 0.0;
    float sin_theta_sqrt_y = sin_theta * sqrt(max(1.0 - y * y, 0.0));
    float e = (cos_theta * acos(y) - x * sin_theta_sqrt_y) * sin_sigma_sq
              + (x > 0.0 ? atan(sin_theta_sqrt_y / x) : PI * 0.5);
    return max(e, 0.0);
}

// A sphere light at a shading point: the diffuse irradiance E (exact, horizon-aware), the
// representative-point direction for the specular lobe (Karis 2013) and its energy factor.
struct LightHit {
    vec3 l_diffuse;     // direction for the diffuse lobe: the centre, raised to the middle
                        // of the visible elevations while the sphere straddles the horizon
    vec3 e_diffuse;     // irradiance for the diffuse lobe (cosine included)
    vec3 l_specular;    // direction used for the specular lobe
    vec3 e_specular;    // irradiance-like factor for the specular lobe (cosine included)
    float widen;        // the roughness the light's size adds to each specular lobe: the
                        // BRDF scales a lobe of roughness alpha by (alpha / (alpha + widen))^2
                        // (Karis 2013; preview_brdf.glsl brdf_specular_area)
    float ff;           // the emitter's projected solid angle (E / L of its diffuse part):
                        // with l_specular it bounds an LTC lobe's tail (ltc_lobes)
};

LightHit eval_sphere(SphereLight light, vec3 p, vec3 n, vec3 v, float alpha) {
    // (shadows are applied by the caller, which knows the constant map index)
    LightHit hit;
    hit.widen = 0.0;
    hit.ff = 0.0;
    vec3 to_c = light.position.xyz - p;
    float d2 = max(dot(to_c, to_c), 1e-20);
    float d = sqrt(d2);
    float r = max(light.position.w, 0.0);
    vec3 lc = to_c / d;
    vec3 L = light.radiance.rgb * sphere_shaping(light, -lc);
#ifdef AREA_LIGHTS_AS_POINTS
    // RenderSettings.area_lights "point" (an accuracy-bench alternative): the sphere as a
    // point at its centre of the same power, radiant intensity pi r^2 L (HdStorm's model).
    L *= PI * r * r > 0.0 ? PI * r * r : 1.0;
    r = 0.0;
#endif
    if (!any(greaterThan(L, vec3(0.0)))) {       // outside the cone: skip the rest
        hit.e_diffuse = vec3(0.0);
        hit.l_diffuse = lc;
        hit.l_specular = lc;
        hit.e_specular = vec3(0.0);
        return hit;
    }
    if (d <= r * (1.0 + 1e-5)) {
        // Inside (or touching) the emitter: the whole hemisphere glows.
        hit.e_diffuse = PI * L;
        hit.l_diffuse = n;
        hit.l_specular = n;          // (ff stays 0: the whole lobe, unbounded)
#ifdef SPHERE_SPECULAR_LTC
        hit.e_specular = L;          // eval_sphere_ltc: the whole lobe
#else
        hit.e_specular = PI * L * max(dot(n, n), 0.0);
#endif
        return hit;
    }
    float sin_sigma_sq = r > 0.0 ? (r * r) / d2 : 0.0;
    float cos_theta = dot(n, lc);
    hit.l_diffuse = lc;
    // beta < sigma  <=>  cos_theta < r / d: the inverse sines only where the sphere
    // straddles the horizon.
    if (r > 0.0 && cos_theta < r / d) {
        float sigma = asin(clamp(r / d, 0.0, 1.0));
        float beta = asin(clamp(cos_theta, -1.0, 1.0));
        {
            float beta_rep = min(max(beta, 0.5 * (beta + sigma)), 0.5 * PI);
            vec3 t = safe_normalize(lc - n * cos_theta, abs(n.z) < 0.9 ? cross(n, vec3(0, 0, 1))
                                                                       : cross(n, vec3(1, 0, 0)));
            hit.l_diffuse = n * sin(beta_rep) + t * cos(beta_rep);
        }
    }
    if (r > 0.0) {
        hit.ff = sphere_form_factor(cos_theta, sin_sigma_sq);
        hit.e_diffuse = L * hit.ff;
    } else {
        // A point: L is its radiant intensity; 1e-4 bounds 1/d^2 (NUMERICS.md).
        hit.e_diffuse = L * max(cos_theta, 0.0) / max(d2, 1e-8);
    }
    // Representative point: the point of the sphere closest to the reflected ray.
    vec3 refl = reflect(-v, n);
    vec3 centre_to_ray = dot(to_c, refl) * refl - to_c;
    float ctr = length(centre_to_ray);
    vec3 closest = to_c + centre_to_ray * clamp(r / max(ctr, 1e-12), 0.0, 1.0);
    vec3 ls = safe_normalize(closest, lc);
    float solid = r > 0.0 ? PI * sin_sigma_sq : 1.0 / max(d2, 1e-8);
    hit.widen = r > 0.0 ? 0.5 * r / d : 0.0;
    hit.l_specular = ls;
#ifdef SPHERE_SPECULAR_LTC
    // eval_sphere_ltc integrates the lobes over the sphere's silhouette: the radiance alone
    // (a point keeps the representative-point form).
    hit.e_specular = r > 0.0 ? L : L * solid * max(dot(n, ls), 0.0);
#else
    hit.e_specular = L * solid * max(dot(n, ls), 0.0);
#endif
    return hit;
}

// Lambert's polygon form factor (times pi) of a quad seen from the origin, clipped to the
// hemisphere of n (Sutherland-Hodgman: a quad becomes at most a pentagon): the exact
// irradiance of a rect light per unit radiance, horizon included. numpy twin:
// materials/lights.py rect_light_irradiance.
float edge_term(vec3 a, vec3 b, vec3 n) {
    vec3 c = cross(a, b);
    float s = length(c);
    if (s < 1e-12) return 0.0;
    float theta = acos(clamp(dot(a, b), -1.0, 1.0));
    return theta * dot(n, c / s);
}

float quad_form_factor(vec3 p0, vec3 p1, vec3 p2, vec3 p3, vec3 n) {
    vec3 q[5];
    int m = 0;
    vec3 src[4] = vec3[4](p0, p1, p2, p3);
    for (int i = 0; i < 4; ++i) {
        vec3 a = src[i], b = src[(i + 1) % 4];
        float da = dot(n, a), db = dot(n, b);
        if (da >= 0.0 && m < 5) { q[m] = a; m++; }
        if ((da >= 0.0) != (db >= 0.0) && m < 5) { q[m] = a + (da / (da - db)) * (b - a); m++; }
    }
    if (m < 3) return 0.0;
    float total = 0.0;
    for (int i = 0; i < 5; ++i) {
        if (i >= m) break;
        vec3 a = normalize(q[i]);
        vec3 b = normalize(q[(i + 1) % m]);
        total += edge_term(a, b, n);
    }
    return abs(0.5 * total);
}

LightHit eval_rect(RectLight light, vec3 p, vec3 n, vec3 v, float alpha) {
    LightHit hit;
    hit.widen = 0.0;
    hit.ff = 0.0;
    light.radiance.rgb *= area_profile(light, p);
    vec3 c = light.centre.xyz - p;
    vec3 u = light.half_u.xyz, w = light.half_v.xyz;
    hit.l_diffuse = safe_normalize(c, n);
    if (dot(light.emit.xyz, -c) <= 0.0) {           // behind the one-sided emitter
        hit.e_diffuse = vec3(0.0); hit.l_specular = hit.l_diffuse; hit.e_specular = vec3(0.0);
        return hit;
    }
    float ff = quad_form_factor(c - u - w, c + u - w, c + u + w, c - u + w, n);
    hit.ff = ff;
    hit.e_diffuse = light.radiance.rgb * ff;
    // Representative point: where the reflected ray meets the light's plane, clamped to the
    // rectangle (Karis 2013), with the energy of the whole area.
    vec3 r = reflect(-v, n);
    vec3 ln = light.emit.xyz;
    float denom = dot(r, ln);
    vec3 hitp = c;
    if (denom < -1e-6) hitp = r * (dot(c, ln) / denom);
    vec3 d = hitp - c;
    float lu = dot(u, u), lw = dot(w, w);
    float su = clamp(dot(d, u) / max(lu, 1e-20), -1.0, 1.0);
    float sw = clamp(dot(d, w) / max(lw, 1e-20), -1.0, 1.0);
    vec3 cl = c + u * su + w * sw;
    hit.l_specular = safe_normalize(cl, hit.l_diffuse);
    float dist = length(cl);
    float radius = sqrt(length(cross(u, w)) * 4.0 / PI);   // the disc of equal area
    hit.widen = 0.5 * radius / max(dist, 1e-6);
    hit.e_specular = light.radiance.rgb * AREA_SPEC_FF(ff);
#ifdef HAS_RECT_TEXTURE
    if (light.texture.w > 0.5) {
        // texture:file: the diffuse part takes the texture's mean over the area (exact for
        // a receiver that sees the texture uniformly weighted, i.e. far away), the specular
        // part the texel at the representative point. The schema puts the texture's min
        // corner st (0,0) at the light's (+X, +Y) and (1,1) at (-X, -Y).
        hit.e_diffuse *= light.texture.rgb;
        vec2 st = vec2(0.5 - 0.5 * su, 0.5 - 0.5 * sw);
        hit.e_specular *= max(texture(u_rect_tex, vec3(st, light.texture.w - 1.0)).rgb,
                              vec3(0.0));
    }
#endif
    return hit;
}

// A DiskLight as the regular 16-gon of the same area (its form factor is within about 0.3%
// of the disc's; exact on-axis values are tested), clipped to the hemisphere like the rect.
#define DISK_SIDES 16
float disk_form_factor(vec3 c, vec3 e1, vec3 e2, vec3 n) {
    vec3 q[DISK_SIDES + 1];
    int m = 0;
    vec3 prev = c + e1;
    float dprev = dot(n, prev);
    for (int i = 1; i <= DISK_SIDES; ++i) {
        float a = 6.28318530718 * float(i) / float(DISK_SIDES);
        vec3 cur = c + e1 * cos(a) + e2 * sin(a);
        float dcur = dot(n, cur);
        if (dprev >= 0.0 && m <= DISK_SIDES) { q[m] = prev; m++; }
        if ((dprev >= 0.0) != (dcur >= 0.0) && m <= DISK_SIDES) {
            q[m] = prev + (dprev / (dprev - dcur)) * (cur - prev); m++;
        }
        prev = cur;
        dprev = dcur;
    }
    if (m < 3) return 0.0;
    float total = 0.0;
    for (int i = 0; i <= DISK_SIDES; ++i) {
        if (i >= m) break;
        total += edge_term(normalize(q[i]), normalize(q[(i + 1) % m]), n);
    }
    return abs(0.5 * total);
}

LightHit eval_disk(RectLight light, vec3 p, vec3 n, vec3 v, float alpha) {
    // Packed like a rect: half_u, half_v are the radius vectors (scaled axes).
    LightHit hit;
    hit.widen = 0.0;
    hit.ff = 0.0;
    light.radiance.rgb *= area_profile(light, p);
    vec3 c = light.centre.xyz - p;
    hit.l_diffuse = safe_normalize(c, n);
    if (dot(light.emit.xyz, -c) <= 0.0) {
        hit.e_diffuse = vec3(0.0); hit.l_specular = hit.l_diffuse; hit.e_specular = vec3(0.0);
        return hit;
    }
    // Equal area: the polygon's circumradius is r * sqrt(2 pi / (N sin(2 pi / N))).
    const float k = 1.01300;    // sqrt(2 pi / (16 sin(2 pi / 16)))
    float ff = disk_form_factor(c, light.half_u.xyz * k, light.half_v.xyz * k, n);
    hit.ff = ff;
    hit.e_diffuse = light.radiance.rgb * ff;
    vec3 r = reflect(-v, n);
    float denom = dot(r, light.emit.xyz);
    vec3 hitp = denom < -1e-6 ? r * (dot(c, light.emit.xyz) / denom) : c;
    vec3 d = hitp - c;
    float radius = length(light.half_u.xyz);
    float dl = length(d);
    vec3 cl = c + (dl > radius ? d * (radius / dl) : d);
    hit.l_specular = safe_normalize(cl, hit.l_diffuse);
    hit.widen = 0.5 * radius / max(length(cl), 1e-6);
    hit.e_specular = light.radiance.rgb * AREA_SPEC_FF(ff);
    return hit;
}

// A CylinderLight (emitting from its side, along its X axis) as its silhouette seen from the
// shading point: the rectangle through the axis, length x diameter, facing the point. It has
// the cylinder's radiance, so its form factor is the cylinder's for a receiver that sees the
// whole side (the caps do not emit); numpy twin: materials/lights.py.
LightHit eval_cylinder(RectLight light, vec3 p, vec3 n, vec3 v, float alpha) {
    // Packed like a rect: half_u = half the length along the axis, half_v.x = radius.
    LightHit hit;
    hit.widen = 0.0;
    hit.ff = 0.0;
    light.radiance.rgb *= area_profile(light, p);
    vec3 c = light.centre.xyz - p;
    vec3 axis = light.half_u.xyz;
    float radius = light.half_v.x;
    vec3 a = safe_normalize(axis, vec3(1.0, 0.0, 0.0));
    vec3 w = c - a * dot(a, c);                       // from the point to the axis, across it
    vec3 side = safe_normalize(cross(a, w), cross(a, vec3(0.0, 1.0, 0.0))) * radius;
    hit.l_diffuse = safe_normalize(c, n);
    if (length(w) <= radius) {                        // inside the emitter
        hit.e_diffuse = PI * light.radiance.rgb; hit.l_specular = n;   // ff 0: unbounded
        hit.e_specular = light.radiance.rgb * AREA_SPEC_FF(PI);
        return hit;
    }
    float ff = quad_form_factor(c - axis - side, c + axis - side, c + axis + side,
                                c - axis + side, n);
    hit.ff = ff;
    hit.e_diffuse = light.radiance.rgb * ff;
    // Representative point: the closest point of the axis segment to the reflected ray.
    vec3 r = reflect(-v, n);
    float rr = dot(r, a);
    float denom = 1.0 - rr * rr;
    float t = denom > 1e-6 ? (dot(c, r) * rr - dot(c, a)) / denom : -dot(c, a);
    t = clamp(t, -length(axis), length(axis));
    vec3 cl = c + a * t;
    hit.l_specular = safe_normalize(cl, hit.l_diffuse);
    hit.widen = 0.5 * radius / max(length(cl), 1e-6);
    hit.e_specular = light.radiance.rgb * AREA_SPEC_FF(ff);
    return hit;
}


#ifdef AREA_SPECULAR_LTC
// Linearly transformed cosines (Heitz, Dupuy, Hill & Neubelt 2016), fitted to this BRDF's GGX
// lobe by materials/ltc.py (numpy twin: ltc.specular and friends). u_ltc layer 0: (a, b, c,
// d) of M = R(theta) [[a, 0, b], [0, c, 0], [d, 0, 1]], layer 1: the lobe's energy split by
// Schlick's weight (A, B) and theta; rows perceptual roughness r = i / (N - 1), columns
// sqrt(1 - n.v) = j / (N - 1).
#ifndef LTC_UNIT
#define LTC_UNIT 20
#endif
layout(binding = LTC_UNIT) uniform sampler2DArray u_ltc;

struct LtcLobe {
    mat3 w;         // world (relative to the point) -> the cosine's space: M^-1 T^T
    vec2 ab;        // E = F0 A + F90 B
};

LtcLobe ltc_lobe(vec3 n, vec3 v, float alpha) {
    float nv = dot(n, v);
    vec3 t = v - n * nv;
    float tl = dot(t, t);
    t = tl > 1e-14 ? t * inversesqrt(tl)
                   : normalize(abs(n.z) < 0.9 ? cross(n, vec3(0.0, 0.0, 1.0))
                                              : cross(n, vec3(1.0, 0.0, 0.0)));
    vec3 b = cross(n, t);
    float size = float(textureSize(u_ltc, 0).x);
    vec2 uv = (vec2(sqrt(max(1.0 - clamp(nv, 0.0, 1.0), 0.0)), sqrt(clamp(alpha, 0.0, 1.0)))
               * (size - 1.0) + 0.5) / size;
    vec4 m = texture(u_ltc, vec3(uv, 0.0));
    vec4 e = texture(u_ltc, vec3(uv, 1.0));
    LtcLobe lobe;
    lobe.ab = e.xy;
    // S^-1 (the shears' 2x2 block inverted in closed form) times R(theta)^T, columns.
    float det = m.x - m.y * m.w;
    mat3 s_inv = mat3(1.0 / det, 0.0, -m.w / det, 0.0, 1.0 / m.z, 0.0, -m.y / det, 0.0,
                      m.x / det);
    float c = cos(e.z), sn = sin(e.z);
    mat3 rt = mat3(c, 0.0, sn, 0.0, 1.0, 0.0, -sn, 0.0, c);
    lobe.w = s_inv * rt * transpose(mat3(t, b, n));
    return lobe;
}

// The LTC integrals (the cosine's form factor / pi of the turned polygon, clipped to its
// horizon) of a parallelogram c +- u +- w and of an equal-area 16-gon c + e1 cos + e2 sin.
float ltc_quad(mat3 w, vec3 c, vec3 u, vec3 v2) {
    return quad_form_factor(w * (c - u - v2), w * (c + u - v2), w * (c + u + v2),
                            w * (c - u + v2), vec3(0.0, 0.0, 1.0)) * (1.0 / PI);
}

// The disc (and a sphere's silhouette) as the equal-area 12-gon (the diffuse part takes a
// 16-gon): its LTC integral is within 1.2 % of the disc's on average, up to tens of percent
// only on the rim of a mirror-like highlight (README "Area-light specular"); the polygon is
// built in the cosine's space (w is linear).
#define LTC_DISK_SIDES 12
float ltc_disk(mat3 w, vec3 c, vec3 e1, vec3 e2) {
    const float k = 1.02333;    // sqrt(2 pi / (12 sin(2 pi / 12)))
    vec3 cw = w * c, aw = w * (e1 * k), bw = w * (e2 * k);
    vec3 q[LTC_DISK_SIDES + 1];
    int m = 0;
    vec3 prev = cw + aw;
    for (int i = 1; i <= LTC_DISK_SIDES; ++i) {
        float t = 6.28318530718 * float(i) / float(LTC_DISK_SIDES);
        vec3 cur = cw + aw * cos(t) + bw * sin(t);
        if (prev.z >= 0.0 && m <= LTC_DISK_SIDES) { q[m] = prev; m++; }
        if ((prev.z >= 0.0) != (cur.z >= 0.0) && m <= LTC_DISK_SIDES) {
            q[m] = prev + (prev.z / (prev.z - cur.z)) * (cur - prev); m++;
        }
        prev = cur;
    }
    if (m < 3) return 0.0;
    float total = 0.0;
    for (int i = 0; i <= LTC_DISK_SIDES; ++i) {
        if (i >= m) break;
        total += edge_term(normalize(q[i]), normalize(q[(i + 1) % m]), vec3(0.0, 0.0, 1.0));
    }
    return abs(0.5 * total) * (1.0 / PI);
}

// shape: 0 the parallelogram (c, a, b), 1 the ellipse (c, a, b), 2 the whole hemisphere.
float ltc_integral(mat3 w, int shape, vec3 c, vec3 a, vec3 b) {
    return shape == 2 ? 1.0 : (shape == 0 ? ltc_quad(w, c, a, b) : ltc_disk(w, c, a, b));
}

// One lobe's integral over the emitter, E I: the LTC's, bounded by the lobe's value at the
// representative point l_rep (where it peaks over the emitter when the lobe is narrower than
// the light or the light lies off the mirror direction) times the emitter's projected solid
// angle ff. The bound removes the fitted cosine's heavy back-scatter tail (a light on the
// viewer's side of a grazing view: up to 10x the lobe there, README "Lights"); it never
// binds near the mirror direction, where D V ff far exceeds the integral.
float ltc_bounded(float i, vec2 ab, float alpha, vec3 n, vec3 v, vec3 l_rep, float ff) {
    float nl = dot(n, l_rep);
    if (nl <= 0.0 || ff <= 0.0) return i;
    vec3 h = normalize(v + l_rep);
    float bound = ggx_d(n, h, alpha) * smith_visibility(dot(n, v), nl, alpha) * ff;
    return min(i, bound / max(ab.x + ab.y, 1e-6));
}

// Both lobes over one emitter shape: the base lobe (F0 A + F90 B) I, dimmed by the coat's
// transmission at n.v and towards the light's centre l_c, plus the clearcoat's own lobe.
// Multiplied by the light's radiance (LightHit.e_specular) it is the specular radiance.
vec3 ltc_lobes(Surface s, vec3 n, vec3 v, LightHit hit, int shape, vec3 c, vec3 a, vec3 b) {
    if (dot(n, v) <= 0.0) return vec3(0.0);
    LtcLobe base = ltc_lobe(n, v, s.alpha);
    float ib = ltc_bounded(ltc_integral(base.w, shape, c, a, b), base.ab, s.alpha, n, v,
                           hit.l_specular, hit.ff);
    vec3 spec = (s.f0 * base.ab.x + s.f90 * base.ab.y) * ib;
#ifdef HAS_CLEARCOAT
    spec *= coat_transmission(s, clamp(dot(n, v), 0.0, 1.0))
          * coat_transmission(s, clamp(dot(n, hit.l_diffuse), 0.0, 1.0));
    LtcLobe coat = ltc_lobe(n, v, s.cc_alpha);
    float ic = ltc_bounded(ltc_integral(coat.w, shape, c, a, b), coat.ab, s.cc_alpha, n, v,
                           hit.l_specular, hit.ff);
    spec += vec3(s.clearcoat * (s.cc_f0 * coat.ab.x + s.cc_f90 * coat.ab.y) * ic);
#endif
    return max(spec, vec3(0.0));
}

vec3 eval_rect_ltc(RectLight light, Surface s, vec3 p, vec3 n, vec3 v, LightHit hit) {
    return ltc_lobes(s, n, v, hit, 0, light.centre.xyz - p, light.half_u.xyz,
                     light.half_v.xyz);
}

vec3 eval_disk_ltc(RectLight light, Surface s, vec3 p, vec3 n, vec3 v, LightHit hit) {
    return ltc_lobes(s, n, v, hit, 1, light.centre.xyz - p, light.half_u.xyz,
                     light.half_v.xyz);
}

// A CylinderLight's specular: the lobes over its silhouette rectangle (eval_cylinder's), the
// whole lobe inside the emitter. An approximation: the side's radiance seen at grazing
// angles and its curvature are not integrated.
vec3 eval_cylinder_ltc(RectLight light, Surface s, vec3 p, vec3 n, vec3 v, LightHit hit) {
    vec3 c = light.centre.xyz - p;
    vec3 axis = light.half_u.xyz;
    float radius = light.half_v.x;
    vec3 a = safe_normalize(axis, vec3(1.0, 0.0, 0.0));
    vec3 w = c - a * dot(a, c);
    vec3 side = safe_normalize(cross(a, w), cross(a, vec3(0.0, 1.0, 0.0))) * radius;
    return ltc_lobes(s, n, v, hit, length(w) <= radius ? 2 : 0, c, axis, side);
}

// A sphere light's specular: the lobes over its silhouette, the disc that bounds the visible
// cap (radius r sqrt(d^2 - r^2) / d at distance d - r^2 / d), so it subtends exactly the
// sphere's solid angle; the whole lobe inside the sphere. A point (radius 0) keeps the
// representative-point lobe.
vec3 eval_sphere_ltc(SphereLight light, Surface s, vec3 p, vec3 n, vec3 v, LightHit hit) {
    float r = max(light.position.w, 0.0);
#ifdef AREA_LIGHTS_AS_POINTS
    r = 0.0;
#endif
    if (r <= 0.0) return brdf_specular_area(s, n, v, hit.l_specular, 0.0);
    vec3 to_c = light.position.xyz - p;
    float d = length(to_c);
    vec3 lc = to_c / max(d, 1e-20);
    float rho = r * sqrt(max(d * d - r * r, 0.0)) / max(d, 1e-20);
    vec3 t = normalize(abs(lc.z) < 0.9 ? cross(lc, vec3(0.0, 0.0, 1.0))
                                        : cross(lc, vec3(1.0, 0.0, 0.0)));
    vec3 b = cross(lc, t);
    return ltc_lobes(s, n, v, hit, d <= r * (1.0 + 1e-5) ? 2 : 1,
                     lc * (d - r * r / max(d, 1e-20)), t * rho, b * rho);
}
#endif
