"""Scenes: obstacle layouts (padded vertical primitives batched over worlds), perfect mazes, guidance fields, and
the modules built on them."""
