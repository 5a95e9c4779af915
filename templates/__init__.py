"""Jinja2 templates that lay out the generated kernels."""
