"""Layer 1: loading the generated kernels, compiling the C ones, the batched routes."""
