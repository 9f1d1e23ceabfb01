"""Render passes, in frame order: shadows (with the lights issue), the single main pass,
transparency, resolve, colour. Passes draw with resources from the registry; they never
read USD and never create GL objects themselves."""
