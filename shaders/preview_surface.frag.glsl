// The single-pass UsdPreviewSurface effect: every input either a constant from the material
// block, a texture, a primvar stream or a display primvar (the shader key's X_SRC / X_TEX /
// X_PV / X_CH defines), all of the scene's lights evaluated in this one pass
// (surface_lighting.glsl), and the AOVs.
// Features whose inputs are constants that disable them are compiled out by the key:
// HAS_CLEARCOAT, HAS_EMISSIVE, HAS_NORMAL_MAP, OPACITY_MASKED, OPACITY_TRANSLUCENT.
#include "frame_constants.glsl"
#include "safe_math.glsl"
#include "instance_flags.glsl"
#include "material.glsl"
#include "preview_brdf.glsl"
#include "lights.glsl"
#include "surface_lighting.glsl"

#include "surface_io.glsl"

#ifndef DIFFUSE_SRC
#define DIFFUSE_SRC SRC_CONST
#endif
#ifndef OPACITY_SRC
#define OPACITY_SRC SRC_CONST
#endif
// The coordinate set of the normal map: its derivative frame is built from it.
#if defined(NORMAL_SRC) && NORMAL_SRC == SRC_TEX
#define NORMAL_ST HDFX_CAT(TEX_ST, NORMAL_TEX)
#else
#define NORMAL_ST v_st
#endif

#ifdef HAS_DOME_OCCLUSION
// The dome's screen-space visibility (ssao.frag.glsl: visibility, view depth), at the same
// size as the frame. A texel of another surface (cut-outs and translucent surfaces are not in
// its prepass) leaves the dome unoccluded.
layout(binding = 14) uniform sampler2D u_dome_ao;
float dome_visibility(vec3 p) {
    vec2 t = texelFetch(u_dome_ao, ivec2(gl_FragCoord.xy), 0).rg;
    float d = -(u_view * vec4(p, 1.0)).z;
    return abs(t.y - d) <= 0.02 * abs(d) ? clamp(t.x, 0.0, 1.0) : 1.0;
}
#endif

void main() {
    // No local copy of the whole block: llvmpipe would gather all of it per fragment.
#define m materials[v_material]
#ifdef TRANSLUCENT_PASS
    bool front = gl_FrontFacing != ((v_flags & FLAG_MIRRORED) != 0u);
    if (!front && (v_flags & FLAG_SINGLE_SIDED) != 0u) discard;
#else
    bool front = gl_FrontFacing;
#endif
    vec3 to_camera = u_exposure.y > 0.5 ? -u_view_dir.xyz : u_camera_pos.xyz - v_world_pos;
    vec3 v = safe_normalize(to_camera, vec3(0.0, 0.0, 1.0));
    vec3 ng = safe_normalize(v_normal, v);
    if (!front) ng = -ng;

    // ---- inputs: a texture channel, a primvar stream, a display primvar or the constant
#if DIFFUSE_SRC == SRC_TEX
    vec3 diffuse_color = pick3(TEX(DIFFUSE_TEX), DIFFUSE_CH);
#elif DIFFUSE_SRC == SRC_PRIMVAR
    vec3 diffuse_color = pick3(HDFX_PV(DIFFUSE_PV), DIFFUSE_CH);
#elif DIFFUSE_SRC == SRC_COLOR
    vec3 diffuse_color = v_color.rgb;
#else
    vec3 diffuse_color = m.diffuse_opacity.rgb;
#endif
#if OPACITY_SRC == SRC_TEX
    float opacity = pick1(TEX(OPACITY_TEX), OPACITY_CH);
#elif OPACITY_SRC == SRC_PRIMVAR
    float opacity = pick1(HDFX_PV(OPACITY_PV), OPACITY_CH);
#elif OPACITY_SRC == SRC_OPACITY
    float opacity = v_color.a;
#else
    float opacity = m.diffuse_opacity.a;
#endif
#if defined(ROUGHNESS_SRC) && ROUGHNESS_SRC == SRC_TEX
    float roughness = pick1(TEX(ROUGHNESS_TEX), ROUGHNESS_CH);
#elif defined(ROUGHNESS_SRC) && ROUGHNESS_SRC == SRC_PRIMVAR
    float roughness = pick1(HDFX_PV(ROUGHNESS_PV), ROUGHNESS_CH);
#else
    float roughness = m.params0.y;
#endif
#if defined(METALLIC_SRC) && METALLIC_SRC == SRC_TEX
    float metallic = pick1(TEX(METALLIC_TEX), METALLIC_CH);
#elif defined(METALLIC_SRC) && METALLIC_SRC == SRC_PRIMVAR
    float metallic = pick1(HDFX_PV(METALLIC_PV), METALLIC_CH);
#else
    float metallic = m.params0.x;
#endif
#if defined(SPECULAR_SRC) && SPECULAR_SRC == SRC_TEX
    vec3 specular_color = pick3(TEX(SPECULAR_TEX), SPECULAR_CH);
#elif defined(SPECULAR_SRC) && SPECULAR_SRC == SRC_PRIMVAR
    vec3 specular_color = pick3(HDFX_PV(SPECULAR_PV), SPECULAR_CH);
#else
    vec3 specular_color = m.specular_workflow.rgb;
#endif
#if defined(CLEARCOAT_SRC) && CLEARCOAT_SRC == SRC_TEX
    float clearcoat = pick1(TEX(CLEARCOAT_TEX), CLEARCOAT_CH);
#elif defined(CLEARCOAT_SRC) && CLEARCOAT_SRC == SRC_PRIMVAR
    float clearcoat = pick1(HDFX_PV(CLEARCOAT_PV), CLEARCOAT_CH);
#else
    float clearcoat = m.params0.z;
#endif
#if defined(CLEARCOAT_ROUGHNESS_SRC) && CLEARCOAT_ROUGHNESS_SRC == SRC_TEX
    float clearcoat_roughness = pick1(TEX(CLEARCOAT_ROUGHNESS_TEX), CLEARCOAT_ROUGHNESS_CH);
#elif defined(CLEARCOAT_ROUGHNESS_SRC) && CLEARCOAT_ROUGHNESS_SRC == SRC_PRIMVAR
    float clearcoat_roughness = pick1(HDFX_PV(CLEARCOAT_ROUGHNESS_PV), CLEARCOAT_ROUGHNESS_CH);
#else
    float clearcoat_roughness = m.params0.w;
#endif
#if defined(IOR_SRC) && IOR_SRC == SRC_TEX
    float ior = pick1(TEX(IOR_TEX), IOR_CH);
#elif defined(IOR_SRC) && IOR_SRC == SRC_PRIMVAR
    float ior = pick1(HDFX_PV(IOR_PV), IOR_CH);
#else
    float ior = m.params1.x;
#endif

    // ---- opacity classes
    opacity = clamp(isnan(opacity) ? 1.0 : opacity, 0.0, 1.0);
#ifdef OPACITY_MASKED
#ifdef ALPHA_TO_COVERAGE
    // Under MSAA the cut-out edge becomes sample coverage (alpha-to-coverage with
    // alpha-to-one), antialiased over one pixel of the opacity gradient.
#if OPACITY_SRC == SRC_CONST
    // A constant opacity has no cut-out edge to antialias: the plain test, so an opacity
    // equal to the threshold is kept as without MSAA (the ramp below gave it half the
    // samples).
    float coverage = opacity < m.params1.y ? 0.0 : 1.0;
#else
    float coverage = clamp((opacity - m.params1.y) / max(fwidth(opacity), 1e-4) + 0.5,
                           0.0, 1.0);
#endif
    if (coverage <= 0.0) discard;
#else
    if (opacity < m.params1.y) discard;
    float coverage = 1.0;
#endif
    opacity = 1.0;
#endif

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

#ifdef SHADING_UNLIT
    // --shading unlit: the surface colour as authored, no lights (geometry checks, previews).
    vec3 diffuse_part = max(diffuse_color, vec3(0.0)), specular_part = vec3(0.0);
    vec3 emissive = vec3(0.0);
#else
    Surface surf = make_surface(diffuse_color, m.specular_workflow.w > 0.5, specular_color,
                                metallic, roughness, clearcoat, clearcoat_roughness, ior);
    vec3 diffuse_part, specular_part;
    shade_lights(surf, v_world_pos, n, v, diffuse_part, specular_part, ng);
#ifdef HAS_DOME_LIGHT
    {
        vec3 dd, ds;
        dome_response(surf, n, v, roughness, clearcoat_roughness, u_dome_radiance.rgb, dd, ds);
#ifdef HAS_OCCLUSION
#if defined(OCCLUSION_SRC) && OCCLUSION_SRC == SRC_TEX
        float occlusion = clamp(pick1(TEX(OCCLUSION_TEX), OCCLUSION_CH), 0.0, 1.0);
#elif defined(OCCLUSION_SRC) && OCCLUSION_SRC == SRC_PRIMVAR
        float occlusion = clamp(pick1(HDFX_PV(OCCLUSION_PV), OCCLUSION_CH), 0.0, 1.0);
#else
        float occlusion = clamp(m.emissive_occlusion.w, 0.0, 1.0);
#endif
        dd *= occlusion;
        ds *= occlusion;
#endif
#ifdef HAS_DOME_OCCLUSION
        {
            // Diffuse: the visible part of the cosine lobe; specular: Lagarde & de Rousiers
            // 2014 (specular occlusion from the visibility, n.v and the GGX alpha).
            float ao = dome_visibility(v_world_pos);
            float so = clamp(pow(clamp(dot(n, v), 0.0, 1.0) + ao,
                                 exp2(-16.0 * surf.alpha - 1.0)) - 1.0 + ao, 0.0, 1.0);
            dd *= ao;
            ds *= so;
        }
#endif
#ifdef HAS_DOME_SHADOWMAPS
        {
            // The dome seen through its own shadow maps (shaders/shadows.glsl
            // dome_shadow_visibility): the cosine with the geometric normal, the specular
            // lobe around the reflection of the shading normal.
            vec2 vis = dome_shadow_visibility(v_world_pos, ng, reflect(-v, n), surf.alpha);
            dd *= vis.x;
            ds *= vis.y;
        }
#endif
#ifdef HAS_DOME_VOLUME
        { vec2 vv = dome_volume_visibility(v_world_pos, ng, n, reflect(-v, n), surf.alpha); dd *= vv.x; ds *= vv.y; }
#endif
        diffuse_part += dd * u_dome_params.x;
        specular_part += ds * u_dome_params.y;
    }
#endif
    vec3 emissive = vec3(0.0);
#ifdef HAS_EMISSIVE
#if defined(EMISSIVE_SRC) && EMISSIVE_SRC == SRC_TEX
    emissive = pick3(TEX(EMISSIVE_TEX), EMISSIVE_CH);
#elif defined(EMISSIVE_SRC) && EMISSIVE_SRC == SRC_PRIMVAR
    emissive = pick3(HDFX_PV(EMISSIVE_PV), EMISSIVE_CH);
#else
    emissive = m.emissive_occlusion.rgb;
#endif
    emissive = max(emissive, vec3(0.0));
#endif
#endif
    // Premultiplied output. opacityMode transparent: a clear surface still reflects (glass),
    // so only the diffuse and emitted light fade with opacity; presence fades everything.
    vec3 radiance;
    if (m.params1.z > 0.5) {
        radiance = (diffuse_part + specular_part + emissive) * opacity;
    } else {
        radiance = (diffuse_part + emissive) * opacity + specular_part;
    }
    vec4 result = vec4(radiance * u_exposure.x, opacity);
#ifdef OPACITY_MASKED
    result.a = coverage;     // read by alpha-to-coverage; alpha-to-one stores 1 per sample
#endif
    o_color = clamp_to_half(result);
    write_aovs(n);
}
