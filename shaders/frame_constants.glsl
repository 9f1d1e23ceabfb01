// Per-frame constants shared by every program of the main pass (std140, binding 0).
layout(std140, binding = 0) uniform FrameConstants {
    mat4 u_view;
    mat4 u_proj;
    mat4 u_view_proj;
    vec4 u_camera_pos;      // xyz world position of the camera
    vec4 u_exposure;        // x: linear exposure scale, y: 1 if orthographic
    vec4 u_view_dir;        // xyz world direction the camera looks along (orthographic headlight)
};
