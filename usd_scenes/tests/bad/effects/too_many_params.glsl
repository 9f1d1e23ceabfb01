// @param float p0 = 0
// @param float p1 = 1
// @param float p2 = 2
// @param float p3 = 3
// @param float p4 = 4
// @param float p5 = 5
// @param float p6 = 6
// @param float p7 = 7
// @param float p8 = 8
// @param float p9 = 9
// @param float p10 = 10
// @param float p11 = 11
// @param float p12 = 12
// @param float p13 = 13
// @param float p14 = 14
// @param float p15 = 15
// @param float p16 = 16
// @param float p17 = 17
// @param float p18 = 18
// @param float p19 = 19
// @param float p20 = 20
// @param float p21 = 21
// @param float p22 = 22
// @param float p23 = 23
vec4 hdfx_effect(EffectInput e) {
    return vec4(vec3(hdfx_param(PARAM_p0).x + hdfx_param(PARAM_p1).x + hdfx_param(PARAM_p2).x + hdfx_param(PARAM_p3).x + hdfx_param(PARAM_p4).x + hdfx_param(PARAM_p5).x + hdfx_param(PARAM_p6).x + hdfx_param(PARAM_p7).x + hdfx_param(PARAM_p8).x + hdfx_param(PARAM_p9).x + hdfx_param(PARAM_p10).x + hdfx_param(PARAM_p11).x + hdfx_param(PARAM_p12).x + hdfx_param(PARAM_p13).x + hdfx_param(PARAM_p14).x + hdfx_param(PARAM_p15).x + hdfx_param(PARAM_p16).x + hdfx_param(PARAM_p17).x + hdfx_param(PARAM_p18).x + hdfx_param(PARAM_p19).x + hdfx_param(PARAM_p20).x + hdfx_param(PARAM_p21).x + hdfx_param(PARAM_p22).x + hdfx_param(PARAM_p23).x) * 0.0, 1.0);
}
