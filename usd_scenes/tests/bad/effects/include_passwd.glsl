#include "/etc/passwd"
vec4 hdfx_effect(EffectInput e) {
    return vec4(0.2, 0.7, 0.3, 1.0);
}
