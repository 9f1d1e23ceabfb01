// The material inputs of a UsdPreviewSurface after textures and primvar readers: every input
// either a constant from the material block, a texture, a primvar stream or a display
// primvar (the shader key's X_SRC / X_TEX / X_PV / X_CH defines). One evaluation shared by
// the forward effect (preview_surface.frag.glsl), the G-buffer pass (gbuffer.frag.glsl) and,
// for the opacity alone, the cut-out depth program (depth_only.frag.glsl, with
// MATERIAL_OPACITY_ONLY: it declares only the varyings the opacity reads). The deferred
// lighting pass takes the struct alone (MATERIAL_INPUTS_STRUCT_ONLY), filled from the
// G-buffer.
// Needs material.glsl and the varyings of surface_io.glsl.
#ifndef HDFX_MATERIAL_INPUTS
#define HDFX_MATERIAL_INPUTS

struct MaterialInputs {
    vec3 diffuse_color;
    float opacity;               // 1 for cut-outs (their edge is `coverage`)
    vec3 specular_color;
    float roughness;
    float metallic;
    float clearcoat;
    float clearcoat_roughness;
    float ior;
    vec3 emissive;               // >= 0; zero without HAS_EMISSIVE
    float occlusion;             // [0, 1]; 1 without HAS_OCCLUSION
    float coverage;              // cut-outs: the alpha-to-coverage alpha; else 1
    vec3 n;                      // the shading normal (normal map applied)
    bool specular_workflow;
    bool presence;               // opacityMode "presence" (fades the specular lobes too)
};

#ifndef MATERIAL_INPUTS_STRUCT_ONLY
#ifndef DIFFUSE_SRC
#define DIFFUSE_SRC SRC_CONST
#endif
#ifndef OPACITY_SRC
#define OPACITY_SRC SRC_CONST
#endif

// The authored opacity (NaN = 1), clamped to [0, 1].
float material_opacity() {
#if OPACITY_SRC == SRC_TEX
    float opacity = pick1(TEX(OPACITY_TEX), OPACITY_CH);
#elif OPACITY_SRC == SRC_PRIMVAR
    float opacity = pick1(HDFX_PV(OPACITY_PV), OPACITY_CH);
#elif OPACITY_SRC == SRC_OPACITY
    float opacity = v_color.a;
#else
    float opacity = materials[v_material].diffuse_opacity.a;
#endif
    return clamp(isnan(opacity) ? 1.0 : opacity, 0.0, 1.0);
}

#ifndef MATERIAL_OPACITY_ONLY
// The coordinate set of the normal map: its derivative frame is built from it.
#if defined(NORMAL_SRC) && NORMAL_SRC == SRC_TEX
#define NORMAL_ST HDFX_CAT(TEX_ST, NORMAL_TEX)
#else
#define NORMAL_ST v_st
#endif


// ng: the geometric normal facing the side seen (front: gl_FrontFacing, mirroring applied);
// v: towards the camera. Cut-out fragments below the threshold are discarded here.
MaterialInputs material_inputs(vec3 v, vec3 ng, bool front) {
    // No local copy of the whole block: llvmpipe would gather all of it per fragment.
#define m materials[v_material]
    MaterialInputs mi;
#if DIFFUSE_SRC == SRC_TEX
    mi.diffuse_color = pick3(TEX(DIFFUSE_TEX), DIFFUSE_CH);
#elif DIFFUSE_SRC == SRC_PRIMVAR
    mi.diffuse_color = pick3(HDFX_PV(DIFFUSE_PV), DIFFUSE_CH);
#elif DIFFUSE_SRC == SRC_COLOR
    mi.diffuse_color = v_color.rgb;
#else
    mi.diffuse_color = m.diffuse_opacity.rgb;
#endif
    float opacity = material_opacity();
#if defined(ROUGHNESS_SRC) && ROUGHNESS_SRC == SRC_TEX
    mi.roughness = pick1(TEX(ROUGHNESS_TEX), ROUGHNESS_CH);
#elif defined(ROUGHNESS_SRC) && ROUGHNESS_SRC == SRC_PRIMVAR
    mi.roughness = pick1(HDFX_PV(ROUGHNESS_PV), ROUGHNESS_CH);
#else
    mi.roughness = m.params0.y;
#endif
#if defined(METALLIC_SRC) && METALLIC_SRC == SRC_TEX
    mi.metallic = pick1(TEX(METALLIC_TEX), METALLIC_CH);
#elif defined(METALLIC_SRC) && METALLIC_SRC == SRC_PRIMVAR
    mi.metallic = pick1(HDFX_PV(METALLIC_PV), METALLIC_CH);
#else
    mi.metallic = m.params0.x;
#endif
#if defined(SPECULAR_SRC) && SPECULAR_SRC == SRC_TEX
    mi.specular_color = pick3(TEX(SPECULAR_TEX), SPECULAR_CH);
#elif defined(SPECULAR_SRC) && SPECULAR_SRC == SRC_PRIMVAR
    mi.specular_color = pick3(HDFX_PV(SPECULAR_PV), SPECULAR_CH);
#else
    mi.specular_color = m.specular_workflow.rgb;
#endif
#if defined(CLEARCOAT_SRC) && CLEARCOAT_SRC == SRC_TEX
    mi.clearcoat = pick1(TEX(CLEARCOAT_TEX), CLEARCOAT_CH);
#elif defined(CLEARCOAT_SRC) && CLEARCOAT_SRC == SRC_PRIMVAR
    mi.clearcoat = pick1(HDFX_PV(CLEARCOAT_PV), CLEARCOAT_CH);
#else
    mi.clearcoat = m.params0.z;
#endif
#if defined(CLEARCOAT_ROUGHNESS_SRC) && CLEARCOAT_ROUGHNESS_SRC == SRC_TEX
    mi.clearcoat_roughness = pick1(TEX(CLEARCOAT_ROUGHNESS_TEX), CLEARCOAT_ROUGHNESS_CH);
#elif defined(CLEARCOAT_ROUGHNESS_SRC) && CLEARCOAT_ROUGHNESS_SRC == SRC_PRIMVAR
    mi.clearcoat_roughness = pick1(HDFX_PV(CLEARCOAT_ROUGHNESS_PV), CLEARCOAT_ROUGHNESS_CH);
#else
    mi.clearcoat_roughness = m.params0.w;
#endif
#if defined(IOR_SRC) && IOR_SRC == SRC_TEX
    mi.ior = pick1(TEX(IOR_TEX), IOR_CH);
#elif defined(IOR_SRC) && IOR_SRC == SRC_PRIMVAR
    mi.ior = pick1(HDFX_PV(IOR_PV), IOR_CH);
#else
    mi.ior = m.params1.x;
#endif
    mi.occlusion = 1.0;
#ifdef HAS_OCCLUSION
#if defined(OCCLUSION_SRC) && OCCLUSION_SRC == SRC_TEX
    mi.occlusion = clamp(pick1(TEX(OCCLUSION_TEX), OCCLUSION_CH), 0.0, 1.0);
#elif defined(OCCLUSION_SRC) && OCCLUSION_SRC == SRC_PRIMVAR
    mi.occlusion = clamp(pick1(HDFX_PV(OCCLUSION_PV), OCCLUSION_CH), 0.0, 1.0);
#else
    mi.occlusion = clamp(m.emissive_occlusion.w, 0.0, 1.0);
#endif
#endif
    mi.emissive = vec3(0.0);
#ifdef HAS_EMISSIVE
#if defined(EMISSIVE_SRC) && EMISSIVE_SRC == SRC_TEX
    mi.emissive = pick3(TEX(EMISSIVE_TEX), EMISSIVE_CH);
#elif defined(EMISSIVE_SRC) && EMISSIVE_SRC == SRC_PRIMVAR
    mi.emissive = pick3(HDFX_PV(EMISSIVE_PV), EMISSIVE_CH);
#else
    mi.emissive = m.emissive_occlusion.rgb;
#endif
    mi.emissive = max(mi.emissive, vec3(0.0));
#endif
    mi.specular_workflow = m.specular_workflow.w > 0.5;
    mi.presence = m.params1.z > 0.5;

    // ---- opacity classes
    mi.coverage = 1.0;
#ifdef OPACITY_MASKED
#ifdef ALPHA_TO_COVERAGE
    // Under MSAA the cut-out edge becomes sample coverage (alpha-to-coverage with
    // alpha-to-one), antialiased over one pixel of the opacity gradient.
#if OPACITY_SRC == SRC_CONST
    // A constant opacity has no cut-out edge to antialias: the plain test, so an opacity
    // equal to the threshold is kept as without MSAA (the ramp below gave it half the
    // samples).
    mi.coverage = opacity < m.params1.y ? 0.0 : 1.0;
#else
    mi.coverage = clamp((opacity - m.params1.y) / max(fwidth(opacity), 1e-4) + 0.5, 0.0, 1.0);
#endif
    if (mi.coverage <= 0.0) discard;
#else
    if (opacity < m.params1.y) discard;
#endif
    opacity = 1.0;
#endif
    mi.opacity = opacity;

    // ---- normal
    vec3 n = ng;
#ifdef HAS_NORMAL_MAP
    {
#if NORMAL_SRC == SRC_TEX
        // A normal map whose file could not be read is no normal map (its load was warned).
        vec3 nt = materials[v_material].tex[NORMAL_TEX].mode.z != 0 ? vec3(0.0)
                                                                       : pick3(TEX(NORMAL_TEX), 4);
#else
        vec3 nt = pick3(HDFX_PV(NORMAL_PV), NORMAL_CH);
#endif
        float len2 = dot(nt, nt);
        // (0.5,0.5,0.5) texels decode to ~0 and NaN texels to NaN: keep the geometric normal.
        if (len2 > 1e-6 && !isnan(len2) && !isinf(len2)) {
            vec3 t = v_tangent.xyz;
            float sgn = v_tangent.w < 0.0 ? -1.0 : 1.0;
            t = t - ng * dot(ng, t);
            if (dot(t, t) < 1e-12 || any(isnan(t))) {
                // No usable vertex tangent (zero-area UVs): derivative frame from st.
                vec3 dp1 = dFdx(v_world_pos), dp2 = dFdy(v_world_pos);
                vec2 du1 = dFdx(NORMAL_ST), du2 = dFdy(NORMAL_ST);
                // Collinear st (a UV line) give parallel derivatives: no frame either.
                float det = du1.x * du2.y - du2.x * du1.y;
                bool frame = abs(det) > 1e-4 * (dot(du1, du1) + dot(du2, du2)) + 1e-30;
                t = frame ? dp1 * du2.y - dp2 * du1.y : vec3(0.0);
                t = t - ng * dot(ng, t);
            }
            if (dot(t, t) > 1e-12 && !any(isnan(t))) {
                t = normalize(t);
                vec3 b = cross(ng, t) * sgn;
                if (!front) b = -b;
                n = safe_normalize(t * nt.x + b * nt.y + ng * nt.z, ng);
            }
        }
    }
    // A perturbed normal facing away from the viewer: bend it back to the horizon.
    float nv = dot(n, v);
    if (nv < 1e-3) n = safe_normalize(n + v * (1e-3 - nv), ng);
#endif
    mi.n = n;
#ifdef SPECULAR_AA
    // Geometric specular anti-aliasing (RenderSettings.specular_aa "on"): GL shades a pixel
    // once at one point, the reference averages the pixel's footprint, so a highlight
    // narrower than a pixel (a small light on a curved glossy surface) is point-sampled.
    // Projected-space NDF filtering of Tokuyoshi & Kaplanyan 2021 ("Stable Geometric
    // Specular Antialiasing with Projected-Space NDF Filtering", JCGT 10(2), Listing 5; after
    // Kaplanyan, Hill, Patney & Lefohn 2016 and Tokuyoshi & Kaplanyan 2019): the shading
    // normal's screen-space derivatives give the variance of the normal over a Gaussian
    // pixel filter of variance SIGMA2 = 1/(2 pi), added to GGX's alpha^2 and clamped at
    // KAPPA = 0.18 (the published constants). Both lobes; the roughness stays perceptual
    // (alpha = roughness^2, preview_brdf.glsl), so alpha^2 = roughness^4.
    {
        const float SIGMA2 = 0.15915494;
        const float KAPPA = 0.18;
        vec3 dndu = dFdx(n), dndv = dFdy(n);
        float kernel2 = min(2.0 * SIGMA2 * (dot(dndu, dndu) + dot(dndv, dndv)), KAPPA);
        if (!(kernel2 >= 0.0)) kernel2 = 0.0;        // NaN derivatives: no widening
        float r = clamp(mi.roughness, 0.0, 1.0);
        float rc = clamp(mi.clearcoat_roughness, 0.0, 1.0);
        if (!isnan(mi.roughness))
            mi.roughness = sqrt(sqrt(clamp(r * r * r * r + kernel2, 0.0, 1.0)));
        if (!isnan(mi.clearcoat_roughness))
            mi.clearcoat_roughness = sqrt(sqrt(clamp(rc * rc * rc * rc + kernel2, 0.0, 1.0)));
    }
#endif
    return mi;
#undef m
}
#endif
#endif
#endif
