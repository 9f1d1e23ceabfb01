"""GLSL sources, assembled by hdfx.shader_source; no Python code lives here."""
