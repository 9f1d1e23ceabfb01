"""GL backend: the context, the resource registry (the only code creating GL objects) and
shader assembly."""
