// The per-point lighting of a UsdPreviewSurface, one library for the forward effect
// (preview_surface.frag.glsl, oit_surface.frag.glsl) and the deferred lighting pass
// (deferred_lighting.frag.glsl): every light (surface_lighting.glsl shade_lights), the dome
// response with its occlusion terms (authored occlusion, the dome's screen-space visibility,
// its shadow maps: calls into their functions), then the opacity composite.
// Needs material_inputs.glsl (the struct), preview_brdf.glsl, lights.glsl,
// surface_lighting.glsl and shadows.glsl (through lights.glsl).
#ifndef HDFX_SURFACE_SHADING
#define HDFX_SURFACE_SHADING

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

// Direct and dome light at world point p (ng: the geometric normal on the side seen, v:
// towards the camera), split into the diffuse lobe and the specular lobes, before opacity
// and exposure.
void shade_surface(MaterialInputs mi, vec3 p, vec3 ng, vec3 v, out vec3 diffuse_part,
                   out vec3 specular_part) {
    vec3 n = mi.n;
    Surface surf = make_surface(mi.diffuse_color, mi.specular_workflow, mi.specular_color,
                                mi.metallic, mi.roughness, mi.clearcoat,
                                mi.clearcoat_roughness, mi.ior);
    shade_lights(surf, p, n, v, diffuse_part, specular_part, ng);
#ifdef HAS_DOME_LIGHT
    {
        vec3 dd, ds;
        dome_response(surf, n, v, mi.roughness, mi.clearcoat_roughness, u_dome_radiance.rgb,
                      dd, ds);
#ifdef HAS_OCCLUSION
        dd *= mi.occlusion;
        ds *= mi.occlusion;
#endif
#ifdef HAS_DOME_OCCLUSION
        {
            // Diffuse: the visible part of the cosine lobe; specular: Lagarde & de Rousiers
            // 2014 (specular occlusion from the visibility, n.v and the GGX alpha).
            float ao = dome_visibility(p);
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
            vec2 vis = dome_shadow_visibility(p, ng, reflect(-v, n), surf.alpha);
            dd *= vis.x;
            ds *= vis.y;
        }
#endif
#ifdef HAS_DOME_VOLUME
        {
            // The dome's visibility traced into a world-space grid (passes/dome_volume.py,
            // shaders/shadows.glsl dome_volume_visibility): diffuse and specular ratios.
            vec3 vis_d, vis_s;
            dome_volume_visibility(p, ng, n, reflect(-v, n), surf.alpha, vis_d, vis_s);
            dd *= vis_d;
            ds *= vis_s;
        }
#endif
        diffuse_part += dd * u_dome_params.x;
        specular_part += ds * u_dome_params.y;
    }
#endif
}

// Premultiplied radiance. opacityMode transparent: a clear surface still reflects (glass),
// so only the diffuse and emitted light fade with opacity; presence fades everything.
// Linear in its parts, so the deferred path adds the emitted part (G-buffer pass) and the
// lit part (lighting pass) separately.
vec3 composite_radiance(vec3 diffuse_part, vec3 specular_part, vec3 emissive, float opacity,
                        bool presence) {
    return presence ? (diffuse_part + specular_part + emissive) * opacity
                    : (diffuse_part + emissive) * opacity + specular_part;
}
#endif
