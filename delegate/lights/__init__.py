"""Lights get a home: a typed light model per light kind (one module each: its physics'
numpy twin named in its docstring, its GPU record packing, its shadow request, its
reference emitter), found through one registry (registry.py); the GPU block layouts
declared once in layout.py and emitted to shaders/light_records.glsl."""
