// @param float gain = 1
vec4 hdfx_effect(EffectInput e) {
    float x = not_declared_anywhere;
    return vec4(x);
}
