// Shadow maps of the single-pass effect: every map lives in one depth atlas (rectangles
// allocated by delegate/passes/shadow_maps.py), read through two units: 12 with hardware
// depth comparison (the PCF taps) and 13 as plain depth (the PCSS blocker search and the
// occluder distance of shadow:distance). Record i of ShadowConstants belongs to the light
// with link bit i (distant 0-7, sphere 8-23, rect/disk/cylinder 24-31).
//
// A lookup: the receiver is pushed along its geometric normal by about a texel (more at
// grazing light: normal-offset bias), and every tap compares against the receiver's own
// plane, projected into the map (its depth is affine in the map coordinates for perspective
// and orthographic maps alike: receiver-plane depth bias), so wide kernels do not self-shadow
// planes. Hard lights (radius 0, treatAsPoint, angle 0, or --shadowFilter pcf) take 2 x 2
// bilinear PCF taps; lights with a size take PCSS: a blocker search over the cone from the
// receiver towards the light, as wide as it is at half the receiver's distance (nearer
// blockers count only inside that; a wider search biases the mean blocker depth on sloped
// casters), then a PCF kernel whose radius follows similar triangles,
//     penumbra half-width = size * (d_receiver - d_blocker) / d_blocker        (local lights)
//     penumbra half-width = tan(angular radius) * (d_receiver - d_blocker)     (distant)
// shaped like the emitter (a disc, or a rectangle for rect lights). ShadowAPI distance and
// falloff weight the shadow by the mean blocker distance (materials/lights.py
// shadow_distance_weight is the numpy twin).

// ShadowRecord, MAX_SHADOW_RECORDS and ShadowConstants: light_records.glsl (declared once in
// delegate/lights/layout.py), included by lights.glsl before this file.
layout(binding = 12) uniform sampler2DShadow u_shadow_atlas;
layout(binding = 13) uniform sampler2D u_shadow_depth;

#ifndef PCSS_SEARCH_TAPS
// 4 gathers + 9 taps: on the sample shot without its dome (4 spots, 640x480, 4x MSAA) the
// draw took 310 ms and FLIP vs the reference 0.1293, against 408 ms / 0.1275 with 8 + 16
// (PCF: 182 ms / 0.1409); the penumbra-width tests hold at either.
#define PCSS_SEARCH_TAPS 4      // gathers (4 texels each)
#endif
#ifndef PCSS_FILTER_TAPS
#define PCSS_FILTER_TAPS 9
#endif
#define PCSS_MAX_UV 0.08        // widest search / kernel radius, in map uv (shadow_maps.py)

// The ShadowAPI distance limit: full shadow up to (distance - falloff) between occluder and
// receiver, fading as x^falloffGamma with x = (distance - delta) / falloff to none at the
// distance, none beyond it. numpy twin: materials/lights.py shadow_distance_weight.
float shadow_distance_weight(float delta, float dist, float falloff, float gamma) {
    if (dist <= 0.0) return 1.0;
    if (delta > dist) return 0.0;
    float f = min(falloff, dist);
    if (f <= 0.0) return 1.0;
    return pow(clamp((dist - delta) / f, 0.0, 1.0), gamma);
}

// Linear depth (from the light, along the map's axis) of a stored z.
float shadow_linear(ShadowRecord rec, float z, bool ortho) {
    return ortho ? rec.depth.y - z * rec.depth.x : rec.depth.y / max(z + rec.depth.x, 1e-12);
}

// Face frame of an omni map for the direction d (light -> point): the face of its major axis
// (delegate/passes/shadow_maps.py cube_face_basis).
int omni_face(vec3 d, out vec3 r, out vec3 u, out vec3 f) {
    vec3 a = abs(d);
    int face;
    if (a.x >= a.y && a.x >= a.z) { face = d.x > 0.0 ? 0 : 1; f = vec3(sign(d.x), 0.0, 0.0); }
    else if (a.y >= a.z) { face = d.y > 0.0 ? 2 : 3; f = vec3(0.0, sign(d.y), 0.0); }
    else { face = d.z > 0.0 ? 4 : 5; f = vec3(0.0, 0.0, sign(d.z)); }
    vec3 ref = (face == 2 || face == 3) ? vec3(0.0, 0.0, 1.0) : vec3(0.0, 1.0, 0.0);
    r = normalize(cross(f, ref));
    u = cross(r, f);
    return face;
}

// (face uv in [0,1], stored z, linear depth) of world point q; w < 0 marks a point behind
// the light.
vec4 shadow_project(ShadowRecord rec, vec3 q, vec3 r, vec3 u, vec3 f, bool omni, bool ortho) {
    if (omni) {
        vec3 d = q - rec.origin.xyz;
        float t = dot(d, f);
        if (t <= 1e-9) return vec4(0.0, 0.0, 0.0, -1.0);
        vec2 ndc = vec2(dot(d, r), dot(d, u)) / t;
        return vec4(ndc * 0.5 + 0.5, rec.depth.y / t - rec.depth.x, t);
    }
    vec4 c = rec.matrix * vec4(q, 1.0);
    if (c.w <= 1e-9) return vec4(0.0, 0.0, 0.0, -1.0);
    vec3 ndc = c.xyz / c.w;
    float z = ndc.z;
    return vec4(ndc.xy * 0.5 + 0.5, z, shadow_linear(rec, z, ortho));
}

float shadow_uv_world(ShadowRecord rec, float d, bool ortho) {
    return ortho ? rec.depth.z : rec.depth.z * d;
}

// Per-pixel rotation of the sample patterns (interleaved gradient noise, Jimenez 2014).
float shadow_noise() {
    return fract(52.9829189 * fract(dot(gl_FragCoord.xy, vec2(0.06711056, 0.00583715))));
}

// Tap i of n on a unit disc (Vogel spiral, rotated) or a unit square (stratified grid).
vec2 shadow_tap(int i, int n, float phi, bool square) {
    if (square) {
        int side = int(sqrt(float(n)) + 0.5);
        float j1 = fract(phi * 7.0 + 0.5);
        vec2 cell = vec2(float(i % side), float(i / side));
        return (cell + vec2(phi, j1)) / float(side) * 2.0 - 1.0;
    }
    float rad = sqrt((float(i) + 0.5) / float(n));
    float th = float(i) * 2.39996323 + 6.28318531 * phi;
    return rad * vec2(cos(th), sin(th));
}

// Visibility-weighted shadow amount (0: lit, 1: fully shadowed, after the distance weight)
// of record idx for the point p with geometric normal ng and light direction l. The map
// kind, the filter and the distance limit come from the shader key (constant arguments: the
// compiler inlines the call and drops the other paths; llvmpipe would otherwise run every
// branch of a uniform-dependent choice under a mask, measured ~4x the cost per light).
// max_uv: the widest PCSS search / kernel radius in map uv.
float shadow_lookup(int idx, vec3 p, vec3 ng, vec3 l, bool omni, bool ortho, bool pcss,
                    bool limited, float max_uv) {
    ShadowRecord rec = u_shadow_rec[idx];
    vec3 fr = vec3(1.0, 0.0, 0.0), fu = vec3(0.0, 1.0, 0.0), ff = vec3(0.0, 0.0, 1.0);
    int face = 0;
    if (omni) face = omni_face(p - rec.origin.xyz, fr, fu, ff);
    float res = rec.depth.w;
    vec4 m0 = shadow_project(rec, p, fr, fu, ff, omni, ortho);
    if (m0.w < 0.0) return 0.0;
    float texel = shadow_uv_world(rec, m0.w, ortho) / res;
    float n_dot_l = clamp(dot(ng, l), 0.0, 1.0);
    vec3 po = p + ng * texel * (1.0 + 2.0 * (1.0 - n_dot_l)) + l * texel * 0.5;
    vec3 t1, t2;
    {   // Duff et al. 2017: an orthonormal basis around ng
        float s = ng.z >= 0.0 ? 1.0 : -1.0;
        float a = -1.0 / (s + ng.z);
        float b = ng.x * ng.y * a;
        t1 = vec3(1.0 + s * ng.x * ng.x * a, s * b, -s * ng.x);
        t2 = vec3(b, s + ng.y * ng.y * a, -ng.y);
    }
    vec4 c0 = shadow_project(rec, po, fr, fu, ff, omni, ortho);
    vec4 c1 = shadow_project(rec, po + t1 * texel, fr, fu, ff, omni, ortho);
    vec4 c2 = shadow_project(rec, po + t2 * texel, fr, fu, ff, omni, ortho);
    if (c0.w < 0.0) return 0.0;
    if (!omni && (any(lessThan(c0.xy, vec2(0.0))) || any(greaterThan(c0.xy, vec2(1.0)))))
        return 0.0;                                   // outside the map: lit
    // Receiver plane: z(uv) = c0.z + dot(g, uv - c0.xy).
    vec2 g = vec2(0.0);
    if (c1.w > 0.0 && c2.w > 0.0) {
        vec2 a1 = c1.xy - c0.xy, a2 = c2.xy - c0.xy;
        float det = a1.x * a2.y - a1.y * a2.x;
        if (abs(det) > 1e-14) {
            float z1 = c1.z - c0.z, z2 = c2.z - c0.z;
            g = vec2(z1 * a2.y - z2 * a1.y, a1.x * z2 - a2.x * z1) / det;
        }
    }
    float inv_res = 1.0 / res;
    // Half a texel of plane slope plus a floor, so bilinear taps never see the receiver.
    float bias = (abs(g.x) + abs(g.y)) * 0.5 * inv_res + 2e-7;
    vec2 base = rec.rect.xy + (omni ? vec2(float(face % 3), float(face / 3)) * rec.rect.zw
                                      : vec2(0.0));
    vec2 lo = vec2(0.5 * inv_res), hi = vec2(1.0 - 0.5 * inv_res);
    float z_r = c0.z;
    float d_r = c0.w;
    float phi = shadow_noise();
    // Blocker search: every texel nearer the light than the receiver's plane.
    float blockers = 0.0, d_sum = 0.0;
    vec2 search = vec2(1.5 * inv_res);
    if (pcss) {
        float d_min = max(0.5 * d_r, 1e-6);     // blockers nearer the light: see above
        search = ortho ? rec.soft.xy * (d_r - d_min) / rec.depth.z
                                   : rec.soft.xy * (d_r - d_min) / (d_min * rec.depth.z * d_r);
        search = clamp(search, vec2(1.5 * inv_res), vec2(max(max_uv, 1.5 * inv_res)));
    }
    if (pcss || limited) {
        int taps = pcss ? PCSS_SEARCH_TAPS : 1;
        for (int i = 0; i < PCSS_SEARCH_TAPS; ++i) {
            if (i >= taps) break;
            vec2 o = pcss ? shadow_tap(i, taps, phi, false) * search : vec2(0.0);
            vec2 uv = clamp(c0.xy + o, lo, hi);
            vec4 zs = textureGather(u_shadow_depth, base + uv * rec.rect.zw);
            float zref = z_r + dot(g, uv - c0.xy) + bias;
            for (int k = 0; k < 4; ++k) {
                if (zs[k] > zref) { blockers += 1.0; d_sum += shadow_linear(rec, zs[k], ortho); }
            }
        }
        if (blockers == 0.0) return 0.0;
    }
    float vis = 0.0;
    float d_b = blockers > 0.0 ? d_sum / blockers : d_r;
    if (pcss) {
        vec2 rad = ortho ? rec.soft.xy * (d_r - d_b) / rec.depth.z
                                     : rec.soft.xy * (d_r - d_b) / (max(d_b, 1e-9)
                                                                    * rec.depth.z * d_r);
        rad = clamp(rad, vec2(0.5 * inv_res), vec2(max(max_uv, 0.5 * inv_res)));
        bool square = rec.soft.z > 0.5;
        // The kernel only in the penumbra: where every searched texel blocks (umbra, vis 0)
        // or none does (lit, returned above) the trip count is 0. An `if` around the kernel
        // would cost the kernel on llvmpipe; a loop whose lanes all have 0 trips costs one
        // masked tap instead of PCSS_FILTER_TAPS.
        // Measured against the kernel under an `if (not umbra)` (CPU ms of the deferred
        // lighting pass, 640x480 4x, medians of 4, two rounds): lights_16 450-458 vs 593-629,
        // the sample shot at frame 12 202-207 vs 227-237; the images are bit-identical.
        int taps_here = blockers > 0.0 && blockers < float(4 * PCSS_SEARCH_TAPS)
                        ? PCSS_FILTER_TAPS : 0;
        for (int i = 0; i < taps_here; ++i) {
            vec2 o = shadow_tap(i, PCSS_FILTER_TAPS, phi, square) * rad;
            vec2 uv = clamp(c0.xy + o, lo, hi);
            float zref = z_r + dot(g, uv - c0.xy) + bias;
            vis += texture(u_shadow_atlas, vec3(base + uv * rec.rect.zw, zref));
        }
        vis /= float(PCSS_FILTER_TAPS);
    } else {
        float q = 0.25 * inv_res;
        for (int i = 0; i < 4; ++i) {
            vec2 o = vec2((i & 1) == 0 ? -q : q, (i & 2) == 0 ? -q : q);
            vec2 uv = clamp(c0.xy + o, lo, hi);
            float zref = z_r + dot(g, o) + bias;
            vis += texture(u_shadow_atlas, vec3(base + uv * rec.rect.zw, zref));
        }
        vis *= 0.25;
    }
    float w = 1.0;
    if (limited) {
        // Occluder-receiver distance along the ray (map depths are axial for local lights).
        float along = ortho ? 1.0 : length(p - rec.origin.xyz) / max(d_r, 1e-12);
        float dist = rec.falloff.w > 0.5 ? d_r * along : rec.falloff.x;
        w = shadow_distance_weight(max(d_r - d_b, 0.0) * along, dist, rec.falloff.y,
                                   rec.falloff.z);
    }
    return (1.0 - vis) * w;
}

float shadow_amount(int idx, vec3 p, vec3 ng, vec3 l, bool omni, bool ortho, bool pcss,
                    bool limited) {
    return shadow_lookup(idx, p, ng, l, omni, ortho, pcss, limited, PCSS_MAX_UV);
}

// The multiplier of a light's contribution at p: shadow:color where shadowed. The map kind
// and the filter are the light group's compile-time choices (surface_lighting.glsl), the
// record b (the light's slot) is data.
#define shadow_tint_of(b, p, ng, l, omni, ortho, pcss, limited) \
    mix(vec3(1.0), u_shadow_rec[b].color.rgb, \
        shadow_amount(b, p, ng, l, omni, ortho, pcss, limited))

#ifdef SHADOW_CASCADES
// Cascaded distant lights (delegate/passes/shadow_maps.py "Cascades", SHADOW_CASCADES).
// Cascade k > 0 of light b lives in record 48 + 3 b + k - 1 (shadow_maps.py cascade_record);
// a cascade record's origin holds
// (x: view depth where its slice ends, y: the blend band before that end, z: its PCSS
// radius cap in map uv: the same world size in every cascade, so penumbrae stay continuous).
// The light's cascade count n is data (the group table's u_light_order[j].y).

int shadow_cascade_record(int b, int k) {
    return k == 0 ? b : 48 + 3 * b + k - 1;
}

// The cascade is chosen by the view depth of p (u_camera_pos, u_view_dir: the frame's
// camera); inside the band at the far end of cascade k the amount blends linearly into
// cascade k + 1's (whose map holds that band too).
float shadow_cascaded(int b, int n, vec3 p, vec3 ng, vec3 l, bool pcss, bool limited) {
    float z = dot(p - u_camera_pos.xyz, u_view_dir.xyz);
    int k = 0;
    for (int i = 0; i < 3; ++i) {
        if (i < n - 1 && z > u_shadow_rec[shadow_cascade_record(b, i)].origin.x) k = i + 1;
    }
    int rk = shadow_cascade_record(b, k);
    vec4 o = u_shadow_rec[rk].origin;
    float s = shadow_lookup(rk, p, ng, l, false, true, pcss, limited, o.z);
    float t = k < n - 1 ? (z - (o.x - o.y)) / max(o.y, 1e-12) : 0.0;
    if (t > 0.0) {
        int rn = shadow_cascade_record(b, k + 1);
        float s1 = shadow_lookup(rn, p, ng, l, false, true, pcss, limited,
                                 u_shadow_rec[rn].origin.z);
        s = mix(s, s1, clamp(t, 0.0, 1.0));
    }
    return s;
}

// (A cascaded group holds only lights with two or more cascades.)
#define shadow_tint_cascaded(b, n, p, ng, l, pcss, limited) \
    mix(vec3(1.0), u_shadow_rec[b].color.rgb, shadow_cascaded(b, n, p, ng, l, pcss, limited))
#else
#define shadow_tint_cascaded(b, n, p, ng, l, pcss, limited) \
    shadow_tint_of(b, p, ng, l, false, true, pcss, limited)
#endif

#ifdef HAS_DOME_SHADOWMAPS
// The dome's own occlusion from DOME_SHADOW_DIRECTIONS orthographic hard-PCF maps, records
// 32 + k (delegate/passes/dome_shadows.py: the directions, their weights and the estimator).
// Record origin = (l_k towards the dome, w_k). Returns (V diffuse, V specular):
//   V      = sum_k w_k max(ng.l_k,0) vis_k / sum_k w_k max(ng.l_k,0)        (1 without weight)
//   V_spec = (sum_k s_k vis_k + c V) / (sum_k s_k + c),  s_k = w_k max(ng.l_k,0) max(r.l_k,0)^e,
//            c = 0.05 sum_k w_k max(ng.l_k,0)
// Unrolled with constant k (constant record index and flags: one inlined lookup each).
#define DOME_SM_TAP(k) { \
    vec4 o_k = u_shadow_rec[32 + k].origin; \
    float c_k = o_k.w * max(dot(ng, o_k.xyz), 0.0); \
    if (c_k > 0.0) { \
        float vis_k = 1.0 - shadow_amount(32 + k, p, ng, o_k.xyz, false, true, false, false); \
        float s_k = c_k * pow(max(dot(r, o_k.xyz), 0.0), e); \
        wd += c_k; vd += c_k * vis_k; ws += s_k; vs += s_k * vis_k; \
    } }
vec2 dome_shadow_visibility(vec3 p, vec3 ng, vec3 r, float alpha) {
    float e = clamp(2.0 / max(alpha * alpha, 1e-4) - 2.0, 0.0, 8.0);
    float wd = 0.0, vd = 0.0, ws = 0.0, vs = 0.0;
    DOME_SM_TAP(0)
#if DOME_SHADOW_DIRECTIONS > 1
    DOME_SM_TAP(1)
#endif
#if DOME_SHADOW_DIRECTIONS > 2
    DOME_SM_TAP(2)
#endif
#if DOME_SHADOW_DIRECTIONS > 3
    DOME_SM_TAP(3)
#endif
#if DOME_SHADOW_DIRECTIONS > 4
    DOME_SM_TAP(4)
#endif
#if DOME_SHADOW_DIRECTIONS > 5
    DOME_SM_TAP(5)
#endif
#if DOME_SHADOW_DIRECTIONS > 6
    DOME_SM_TAP(6)
#endif
#if DOME_SHADOW_DIRECTIONS > 7
    DOME_SM_TAP(7)
#endif
#if DOME_SHADOW_DIRECTIONS > 8
    DOME_SM_TAP(8)
#endif
#if DOME_SHADOW_DIRECTIONS > 9
    DOME_SM_TAP(9)
#endif
#if DOME_SHADOW_DIRECTIONS > 10
    DOME_SM_TAP(10)
#endif
#if DOME_SHADOW_DIRECTIONS > 11
    DOME_SM_TAP(11)
#endif
#if DOME_SHADOW_DIRECTIONS > 12
    DOME_SM_TAP(12)
#endif
#if DOME_SHADOW_DIRECTIONS > 13
    DOME_SM_TAP(13)
#endif
#if DOME_SHADOW_DIRECTIONS > 14
    DOME_SM_TAP(14)
#endif
#if DOME_SHADOW_DIRECTIONS > 15
    DOME_SM_TAP(15)
#endif
    if (wd <= 0.0) return vec2(1.0);
    float v_d = vd / wd;
    float c = 0.05 * wd;
    return vec2(v_d, (vs + c * v_d) / (ws + c));
}
#undef DOME_SM_TAP
#endif

#ifdef HAS_DOME_VOLUME
// The dome's own occlusion traced into a world-space grid (delegate/passes/dome_volume.py):
// per point and colour channel the order-2 SH polynomial of the visible dome's
// clamped-cosine sum; units 21, 22 (red c0..c3, c4..c7), 23, 26 (green), 27, 28 (blue),
// 29 (c8 of red, green, blue; validity), premultiplied by the validity (0 inside geometry);
// unit 24 texel 0 = (grid origin, cell), 1 = (1 / dims), 2..8 the coefficients with every
// direction visible in the same order. Sampled trilinearly half a cell off the surface
// along the geometric normal; gives per channel V diffuse = E_occ(n) / E_all(n) and V
// specular the same at r (glossy lobes: deconvolved, below) blended towards V diffuse by
// alpha^2.
layout(binding = 21) uniform sampler3D u_dome_vol_r0;
layout(binding = 22) uniform sampler3D u_dome_vol_r1;
layout(binding = 23) uniform sampler3D u_dome_vol_g0;
layout(binding = 26) uniform sampler3D u_dome_vol_g1;
layout(binding = 27) uniform sampler3D u_dome_vol_b0;
layout(binding = 28) uniform sampler3D u_dome_vol_b1;
layout(binding = 29) uniform sampler3D u_dome_vol_c8;
layout(binding = 24) uniform sampler2D u_dome_vol_frame;
float dome_sh_eval(vec4 a, vec4 b, float c8, vec3 d) {
    return a.x + a.y * d.y + a.z * d.z + a.w * d.x + b.x * d.x * d.y + b.y * d.y * d.z
         + b.z * (3.0 * d.z * d.z - 1.0) + b.w * d.x * d.z + c8 * (d.x * d.x - d.y * d.y);
}
// (occluded, unoccluded) at direction d of one set of coefficients: the occluded (a, b, c8)
// and the unoccluded (fa, fb, fc); ka / k2 scale bands 1 / 2 (1: the clamped cosine's
// convolution, as stored).
vec2 dome_volume_read(vec4 a, vec4 b, float c8, vec4 fa, vec4 fb, float fc, vec3 d,
                      vec4 ka, float k2) {
    return vec2(dome_sh_eval(a * ka, b * k2, c8 * k2, d),
                max(dome_sh_eval(fa * ka, fb * k2, fc * k2, d), 1e-3 * fa.x));
}
void dome_volume_visibility(vec3 p, vec3 ng, vec3 n, vec3 r, float alpha,
                            out vec3 vis_d, out vec3 vis_s) {
    vec4 f0 = texelFetch(u_dome_vol_frame, ivec2(0, 0), 0);
    vec4 f1 = texelFetch(u_dome_vol_frame, ivec2(1, 0), 0);
    vec4 fc8 = texelFetch(u_dome_vol_frame, ivec2(8, 0), 0);
    vec3 uvw = ((p + ng * (0.5 * f0.w) - f0.xyz) / f0.w + 0.5) * f1.xyz;
    vec4 c8 = texture(u_dome_vol_c8, uvw);
    // No valid point around (deep inside geometry): unoccluded.
    float ok = step(1e-3, c8.w);
    float inv = ok / max(c8.w, 1e-3);
#ifdef DOME_VOLUME_COSINE_SPECULAR
    vec4 ka = vec4(1.0);
    float k2 = 1.0;
#else
    // A glossy lobe is far narrower than the clamped cosine the coefficients are convolved
    // with: for alpha below 0.05 the bands are deconvolved by the cosine's own factors
    // (A_0 / A_1 = 1.5, A_0 / A_2 = 4; Ramamoorthi & Hanrahan 2001), the sharpest order-2
    // visibility along r, blended back to the cosine form by alpha 0.3, where the order-2
    // ringing measured worse (RenderSettings.dome_specular_occlusion; README). The blend
    // spans 0.05-0.3 so that a roughness ramp stays smooth (usd_scenes/hard_cases
    // furnace_metal: a step of 0.053 of the peak between frames with 0.05-0.15, 0.037 now).
    float g = 1.0 - smoothstep(0.05, 0.3, alpha);
    vec4 ka = vec4(1.0, vec3(mix(1.0, 1.5, g)));
    float k2 = mix(1.0, 4.0, g);
#endif
    vec4 r0 = texture(u_dome_vol_r0, uvw), r1 = texture(u_dome_vol_r1, uvw);
    vec4 g0 = texture(u_dome_vol_g0, uvw), g1 = texture(u_dome_vol_g1, uvw);
    vec4 b0 = texture(u_dome_vol_b0, uvw), b1 = texture(u_dome_vol_b1, uvw);
    vec4 fr0 = texelFetch(u_dome_vol_frame, ivec2(2, 0), 0);
    vec4 fr1 = texelFetch(u_dome_vol_frame, ivec2(3, 0), 0);
    vec4 fg0 = texelFetch(u_dome_vol_frame, ivec2(4, 0), 0);
    vec4 fg1 = texelFetch(u_dome_vol_frame, ivec2(5, 0), 0);
    vec4 fb0 = texelFetch(u_dome_vol_frame, ivec2(6, 0), 0);
    vec4 fb1 = texelFetch(u_dome_vol_frame, ivec2(7, 0), 0);
    // Diffuse: the cosine read at n per channel. Specular: the luminance of the channels'
    // sums (the polynomials are linear in their coefficients, so the luminance-weighted
    // coefficients give it in one read), cosine and glossy at r.
    const vec3 luma = vec3(0.2126, 0.7152, 0.0722);
    vec2 er = dome_volume_read(r0, r1, c8.x, fr0, fr1, fc8.x, n, vec4(1.0), 1.0);
    vec2 eg = dome_volume_read(g0, g1, c8.y, fg0, fg1, fc8.y, n, vec4(1.0), 1.0);
    vec2 eb = dome_volume_read(b0, b1, c8.z, fb0, fb1, fc8.z, n, vec4(1.0), 1.0);
    vec4 la = luma.x * r0 + luma.y * g0 + luma.z * b0;
    vec4 lb = luma.x * r1 + luma.y * g1 + luma.z * b1;
    vec4 fla = luma.x * fr0 + luma.y * fg0 + luma.z * fb0;
    vec4 flb = luma.x * fr1 + luma.y * fg1 + luma.z * fb1;
    float lc8 = dot(luma, c8.xyz), flc8 = dot(luma, fc8.xyz);
    vec2 lc = dome_volume_read(la, lb, lc8, fla, flb, flc8, r, vec4(1.0), 1.0);
    vec2 ls = dome_volume_read(la, lb, lc8, fla, flb, flc8, r, ka, k2);
    // Diffuse: per channel, the visible dome's colour. Specular: one ratio of the channels'
    // luminance (the per-channel ratio at r tinted the wood floor's too-wide order-2 lobe
    // towards the sky's blue: README "Accuracy and cost"). The glossy read is trusted as far
    // as its unoccluded sum at r holds up against the cosine one: where the deconvolved
    // order-2 polynomial rings (a dome whose light sits in a few texels, away from r) it
    // falls back to the cosine read instead of dividing two ringing values.
    vec3 occ_n = vec3(er.x, eg.x, eb.x) * inv, all_n = vec3(er.y, eg.y, eb.y);
    float vs_c = clamp(lc.x * inv / lc.y, 0.0, 1.0);
    float vs_g = clamp(ls.x * inv / ls.y, 0.0, 1.0);
    float vs = mix(vs_c, vs_g, clamp(ls.y / lc.y, 0.0, 1.0));
    vis_d = clamp(mix(vec3(1.0), occ_n / all_n, ok), 0.0, 1.0);
    vis_s = clamp(mix(vec3(mix(1.0, vs, ok)), vis_d, clamp(alpha * alpha, 0.0, 1.0)), 0.0,
                  1.0);
}
#endif
