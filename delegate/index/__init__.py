"""The render index: prims by path, their dirty bits, and the synced CPU-side data.

Nothing here reads USD (that is the scene delegate's job) or touches GL (that is the
resource registry's). The synced data kept on the prims is plain numpy, so that the GL
backend and the CPU reference renderer consume the same prims.
"""
