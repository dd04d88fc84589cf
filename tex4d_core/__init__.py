"""Tex4D core library: mesh sequences, UV, cameras, G-buffers, the synced sampler,
baking, interpolation and export. Usable without ComfyUI and without the node code."""
