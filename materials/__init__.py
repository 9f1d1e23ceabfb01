"""The material library: UsdShade network reading and the CPU BRDF (numpy twin of the GLSL)."""
