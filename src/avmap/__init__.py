"""avmap: speech-driven lip animation by Fused HMM inversion."""
__version__ = "0.1.0"
