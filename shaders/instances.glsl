// Per-instance constants (std430, binding 0): one row per drawn copy of a mesh.
struct Instance {
    mat4 model;
    mat4 normal_matrix;     // inverse transpose of model's upper 3x3 (in a mat4 for alignment)
    uvec4 ids;              // x: primId, y: flags (bit 0 single-sided, bit 1 mirrored),
                            // z: material slot, w: light-link mask (bit per light:
                            // distant 0-7, sphere 8-23, rect/disk/cylinder 24-31)
};
layout(std430, binding = 0) readonly buffer Instances {
    Instance instances[];
};
#include "instance_flags.glsl"
