// Light constants and the light models of the single-pass effect. The CPU packs the lights
// (hdfx.passes.lighting); per-type counts are compile-time (NUM_DISTANT_LIGHTS,
// NUM_SPHERE_LIGHTS) and the loop is unrolled with constant indices (see surface_lighting.glsl).
// Units follow the UsdLux clarification proposal (as hdEmbree): radiance in nits, a
// normalized distant light's intensity is lux. numpy twins: materials/lights.py.
#ifndef MAX_DISTANT_LIGHTS
#define MAX_DISTANT_LIGHTS 8
#endif
#ifndef MAX_SPHERE_LIGHTS
#define MAX_SPHERE_LIGHTS 16
#endif

struct DistantLight {
    vec4 direction;     // xyz: unit vector towards the light (world); w: angular radius (rad)
    vec4 irradiance;    // rgb: irradiance on a surface facing the light
    vec4 params;        // x: diffuse multiplier, y: specular multiplier
    vec4 shadow_color;  // rgb: shadow:color; w: shadow map slot
    vec4 shadow_params; // x: world size of a map texel, y: resolution
    mat4 shadow_matrix; // world -> the map's reversed-Z orthographic clip space
};

struct SphereLight {
    vec4 position;      // xyz: centre (world); w: radius (0: a point)
    vec4 radiance;      // rgb: radiance L of the surface (nits, normalize already applied);
                        // for a point: its radiant intensity
    vec4 params;        // x: diffuse multiplier, y: specular multiplier
    vec4 axis;          // xyz: emission axis (the light's -Z, world); w: 1 if shaped
    vec4 cone;          // x: cos(coneAngle), y: cos(coneAngle * (1 - softness)), z: focus,
                        // w: 1 for an omnidirectional (atlas) shadow map
    vec4 focus_tint;    // rgb: focusTint
    vec4 shadow_color;  // rgb: shadow:color; w: shadow map slot
    vec4 shadow_params; // x: shadow-map texel size per unit distance, y: resolution,
                        // z, w: omni reversed-Z constants A, B (z = B / t - A)
    mat4 shadow_matrix; // world -> the light's reversed-Z clip space
};

#ifndef SPHERE_SHADOW_MASK
#define SPHERE_SHADOW_MASK 0
#endif
#ifndef DISTANT_SHADOW_MASK
#define DISTANT_SHADOW_MASK 0
#endif
layout(binding = 12) uniform sampler2DShadow u_shadow[MAX_SPHERE_LIGHTS];
layout(binding = 28) uniform sampler2DShadow u_dshadow[4];

// Shadow-map visibility at p (1 lit, 0 shadowed): normal-offset bias of about a texel
// (``texel``: its world size at p), more at grazing light (NUMERICS.md), and 2x2 bilinear PCF
// taps at quarter-texel offsets. Points outside the map are lit.
float shadow_lookup(sampler2DShadow map, mat4 shadow_matrix, float texel, float resolution,
                    vec3 p, vec3 ng, vec3 l) {
    float n_dot_l = clamp(dot(ng, l), 0.0, 1.0);
    vec3 po = p + ng * texel * (1.0 + 2.0 * (1.0 - n_dot_l)) + l * texel * 0.5;
    vec4 c = shadow_matrix * vec4(po, 1.0);
    if (c.w <= 0.0) return 1.0;
    vec3 ndc = c.xyz / c.w;
    vec2 uv = ndc.xy * 0.5 + 0.5;
    if (any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0)))) return 1.0;
#if defined(SHADOW_PCF_TAPS) && SHADOW_PCF_TAPS == 1
    return texture(map, vec3(uv, ndc.z));          // one bilinear 2x2 comparison
#else
    float d = 0.25 / resolution;
    float v = texture(map, vec3(uv + vec2(-d, -d), ndc.z))
            + texture(map, vec3(uv + vec2(d, -d), ndc.z))
            + texture(map, vec3(uv + vec2(-d, d), ndc.z))
            + texture(map, vec3(uv + vec2(d, d), ndc.z));
    return v * 0.25;
#endif
}

// Omnidirectional maps: six 90-degree faces in a 3 x 2 atlas (delegate/passes/lighting.py
// cube_face_basis: the face of the major axis of p - light; right = forward x ref, ref +Y,
// or +Z for the +-Y faces; up = right x forward).
float omni_shadow(sampler2DShadow map, SphereLight light, vec3 p, vec3 ng, vec3 l) {
    float res = light.shadow_params.y;
    float texel = light.shadow_params.x * length(light.position.xyz - p);
    float n_dot_l = clamp(dot(ng, l), 0.0, 1.0);
    vec3 d = p + ng * texel * (1.0 + 2.0 * (1.0 - n_dot_l)) + l * texel * 0.5
             - light.position.xyz;
    vec3 a = abs(d);
    int face;
    vec3 f;
    if (a.x >= a.y && a.x >= a.z) { face = d.x > 0.0 ? 0 : 1; f = vec3(sign(d.x), 0.0, 0.0); }
    else if (a.y >= a.z) { face = d.y > 0.0 ? 2 : 3; f = vec3(0.0, sign(d.y), 0.0); }
    else { face = d.z > 0.0 ? 4 : 5; f = vec3(0.0, 0.0, sign(d.z)); }
    vec3 ref = (face == 2 || face == 3) ? vec3(0.0, 0.0, 1.0) : vec3(0.0, 1.0, 0.0);
    vec3 r = normalize(cross(f, ref));
    vec3 u = cross(r, f);
    float t = max(dot(d, f), 1e-6);
    vec2 ndc = vec2(dot(d, r), dot(d, u)) / t;
    float z = light.shadow_params.w / t - light.shadow_params.z;
    vec2 uv = clamp(ndc * 0.5 + 0.5, vec2(0.75 / res), vec2(1.0 - 0.75 / res));
    vec2 origin = vec2(float(face % 3), float(face / 3));
    float q = 0.25 / res;
    float v = 0.0;
    for (int i = 0; i < 4; ++i) {
        vec2 o = vec2((i & 1) == 0 ? -q : q, (i & 2) == 0 ? -q : q);
        vec2 auv = (origin + uv + o) / vec2(3.0, 2.0);
        v += texture(map, vec3(auv, z));
    }
    return v * 0.25;
}

float shadow_visibility(sampler2DShadow map, SphereLight light, vec3 p, vec3 ng, vec3 l) {
    if (light.cone.w > 0.5) return omni_shadow(map, light, p, ng, l);
    float texel = light.shadow_params.x * length(light.position.xyz - p);
    return shadow_lookup(map, light.shadow_matrix, texel, light.shadow_params.y, p, ng, l);
}

float distant_shadow(sampler2DShadow map, DistantLight light, vec3 p, vec3 ng) {
    return shadow_lookup(map, light.shadow_matrix, light.shadow_params.x,
                         light.shadow_params.y, p, ng, light.direction.xyz);
}

// ShapingAPI: the cone cuts emission beyond coneAngle with a smooth edge over the outer
// softness fraction; focus tints off-axis emission towards focusTint.
vec3 sphere_shaping(SphereLight light, vec3 from_light) {
    if (light.axis.w < 0.5) return vec3(1.0);
    float c = dot(light.axis.xyz, from_light);
    float cone = light.cone.y > light.cone.x + 1e-6
        ? smoothstep(light.cone.x, light.cone.y, c) : (c >= light.cone.x ? 1.0 : 0.0);
    vec3 focus = light.cone.z > 0.0
        ? mix(light.focus_tint.rgb, vec3(1.0), pow(max(c, 0.0), light.cone.z)) : vec3(1.0);
    return cone * focus;
}

#ifndef MAX_RECT_LIGHTS
#define MAX_RECT_LIGHTS 8
#endif

struct RectLight {
    vec4 centre;        // xyz: centre (world)
    vec4 half_u;        // xyz: half the width along the light's X (world, scaled)
    vec4 half_v;        // xyz: half the height along the light's Y
    vec4 emit;          // xyz: emission direction (the light's -Z); w: 1 disk, 2 cylinder
    vec4 radiance;      // rgb: radiance L (normalize applied)
    vec4 params;        // x: diffuse multiplier, y: specular multiplier
};

layout(std140, binding = 1) uniform LightConstants {
    DistantLight u_distant[MAX_DISTANT_LIGHTS];
    SphereLight u_sphere[MAX_SPHERE_LIGHTS];
    vec4 u_dome_radiance;   // rgb: the dome's radiance (uniform; a texture's mean for now)
    vec4 u_dome_params;     // x: diffuse multiplier, y: specular multiplier
    RectLight u_rect[MAX_RECT_LIGHTS];
};



// Split-sum table of the specular lobe under uniform light (materials/dfg.py, computed by
// the numpy BRDF): (A, B) with E_spec = F0 A + F90 B, rows roughness, columns n.v.
layout(binding = 3) uniform sampler2D u_dfg;

vec2 dfg_lookup(float n_dot_v, float roughness) {
    // Texel i holds mu, r = (i + 0.5) / size, exactly where GL puts texel centres: the
    // coordinates are the values themselves (clamp-to-edge beyond the outer centres).
    return texture(u_dfg, vec2(clamp(n_dot_v, 0.0, 1.0), clamp(roughness, 0.0, 1.0))).rg;
}

// A uniform environment of radiance L (the dome): diffuse d * T(n.v) * L (the Fresnel-coupled
// Lambert integrates to that, since T_avg is T's cosine-weighted mean), specular
// (F0 A + F90 B) L from the split-sum table, clearcoat likewise on top.
void dome_response(Surface s, vec3 n, vec3 v, float roughness, float cc_roughness, vec3 L,
                   out vec3 d, out vec3 sp) {
    float nv = clamp(dot(n, v), 1e-4, 1.0);
    vec3 t_v = (vec3(1.0) - fresnel(s.f0_t, s.f90_t, nv)) * coat_transmission(s, nv);
    d = s.diffuse * t_v * L;
    vec2 ab = dfg_lookup(nv, roughness);
    sp = (s.f0 * ab.x + s.f90 * ab.y) * L;
#ifdef HAS_CLEARCOAT
    float ct = coat_transmission(s, nv);
    vec2 abc = dfg_lookup(nv, cc_roughness);
    sp = sp * ct * ct + s.clearcoat * (s.cc_f0 * abc.x + s.cc_f90 * abc.y) * L;
#endif
}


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
};

LightHit eval_sphere(SphereLight light, vec3 p, vec3 n, vec3 v, float alpha) {
    // (shadows are applied by the caller, which knows the constant map index)
    LightHit hit;
    vec3 to_c = light.position.xyz - p;
    float d2 = max(dot(to_c, to_c), 1e-20);
    float d = sqrt(d2);
    float r = max(light.position.w, 0.0);
    vec3 lc = to_c / d;
    vec3 L = light.radiance.rgb * sphere_shaping(light, -lc);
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
        hit.l_specular = n;
        hit.e_specular = PI * L * max(dot(n, n), 0.0);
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
        hit.e_diffuse = L * sphere_form_factor(cos_theta, sin_sigma_sq);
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
    float alpha_wide = clamp(alpha + (r > 0.0 ? 0.5 * r / d : 0.0), 0.0, 1.0);
    float norm = (alpha / max(alpha_wide, 1e-6));
    hit.l_specular = ls;
    hit.e_specular = L * solid * max(dot(n, ls), 0.0) * norm * norm;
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
    vec3 c = light.centre.xyz - p;
    vec3 u = light.half_u.xyz, w = light.half_v.xyz;
    hit.l_diffuse = safe_normalize(c, n);
    if (dot(light.emit.xyz, -c) <= 0.0) {           // behind the one-sided emitter
        hit.e_diffuse = vec3(0.0); hit.l_specular = hit.l_diffuse; hit.e_specular = vec3(0.0);
        return hit;
    }
    float ff = quad_form_factor(c - u - w, c + u - w, c + u + w, c - u + w, n);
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
    vec3 cl = c + u * clamp(dot(d, u) / max(lu, 1e-20), -1.0, 1.0)
                + w * clamp(dot(d, w) / max(lw, 1e-20), -1.0, 1.0);
    hit.l_specular = safe_normalize(cl, hit.l_diffuse);
    float dist = length(cl);
    float radius = sqrt(length(cross(u, w)) * 4.0 / PI);   // the disc of equal area
    float alpha_wide = clamp(alpha + 0.5 * radius / max(dist, 1e-6), 0.0, 1.0);
    float norm = alpha / max(alpha_wide, 1e-6);
    hit.e_specular = light.radiance.rgb * ff * norm * norm;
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
    vec3 c = light.centre.xyz - p;
    hit.l_diffuse = safe_normalize(c, n);
    if (dot(light.emit.xyz, -c) <= 0.0) {
        hit.e_diffuse = vec3(0.0); hit.l_specular = hit.l_diffuse; hit.e_specular = vec3(0.0);
        return hit;
    }
    // Equal area: the polygon's circumradius is r * sqrt(2 pi / (N sin(2 pi / N))).
    const float k = 1.01300;    // sqrt(2 pi / (16 sin(2 pi / 16)))
    float ff = disk_form_factor(c, light.half_u.xyz * k, light.half_v.xyz * k, n);
    hit.e_diffuse = light.radiance.rgb * ff;
    vec3 r = reflect(-v, n);
    float denom = dot(r, light.emit.xyz);
    vec3 hitp = denom < -1e-6 ? r * (dot(c, light.emit.xyz) / denom) : c;
    vec3 d = hitp - c;
    float radius = length(light.half_u.xyz);
    float dl = length(d);
    vec3 cl = c + (dl > radius ? d * (radius / dl) : d);
    hit.l_specular = safe_normalize(cl, hit.l_diffuse);
    float alpha_wide = clamp(alpha + 0.5 * radius / max(length(cl), 1e-6), 0.0, 1.0);
    float norm = alpha / max(alpha_wide, 1e-6);
    hit.e_specular = light.radiance.rgb * ff * norm * norm;
    return hit;
}

// A CylinderLight (emitting from its side, along its X axis) as its silhouette seen from the
// shading point: the rectangle through the axis, length x diameter, facing the point. It has
// the cylinder's radiance, so its form factor is the cylinder's for a receiver that sees the
// whole side (the caps do not emit); numpy twin: materials/lights.py.
LightHit eval_cylinder(RectLight light, vec3 p, vec3 n, vec3 v, float alpha) {
    // Packed like a rect: half_u = half the length along the axis, half_v.x = radius.
    LightHit hit;
    vec3 c = light.centre.xyz - p;
    vec3 axis = light.half_u.xyz;
    float radius = light.half_v.x;
    vec3 a = safe_normalize(axis, vec3(1.0, 0.0, 0.0));
    vec3 w = c - a * dot(a, c);                       // from the point to the axis, across it
    vec3 side = safe_normalize(cross(a, w), cross(a, vec3(0.0, 1.0, 0.0))) * radius;
    hit.l_diffuse = safe_normalize(c, n);
    if (length(w) <= radius) {                        // inside the emitter
        hit.e_diffuse = PI * light.radiance.rgb; hit.l_specular = n;
        hit.e_specular = PI * light.radiance.rgb;
        return hit;
    }
    float ff = quad_form_factor(c - axis - side, c + axis - side, c + axis + side,
                                c - axis + side, n);
    hit.e_diffuse = light.radiance.rgb * ff;
    // Representative point: the closest point of the axis segment to the reflected ray.
    vec3 r = reflect(-v, n);
    float rr = dot(r, a);
    float denom = 1.0 - rr * rr;
    float t = denom > 1e-6 ? (dot(c, r) * rr - dot(c, a)) / denom : -dot(c, a);
    t = clamp(t, -length(axis), length(axis));
    vec3 cl = c + a * t;
    hit.l_specular = safe_normalize(cl, hit.l_diffuse);
    float alpha_wide = clamp(alpha + 0.5 * radius / max(length(cl), 1e-6), 0.0, 1.0);
    float norm = alpha / max(alpha_wide, 1e-6);
    hit.e_specular = light.radiance.rgb * ff * norm * norm;
    return hit;
}
