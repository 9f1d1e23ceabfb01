// Bits of Instance.ids.y, shared by the vertex and fragment stages.
const uint FLAG_SINGLE_SIDED = 1u;
const uint FLAG_MIRRORED = 2u;
