"""hdfx: a Hydra-style USD render delegate on OpenGL."""
__version__ = "0.1.0"
