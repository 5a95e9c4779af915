"""The one Jinja2 environment of the report and the Markdown pages (isoride/present/templates/).

Strict: an undefined name is an error, HTML and SVG are autoescaped, blocks leave no stray
whitespace. Templates only lay out what Python computed and formatted.
"""
from __future__ import annotations

from functools import lru_cache

__all__ = ["environment", "render"]


@lru_cache(maxsize=1)
def environment():
    import jinja2

    return jinja2.Environment(
        loader=jinja2.PackageLoader("isoride.present", "templates"),
        undefined=jinja2.StrictUndefined,
        autoescape=jinja2.select_autoescape(enabled_extensions=("html.jinja", "svg.jinja"),
                                            default_for_string=False, default=False),
        trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)


def render(template: str, /, **context) -> str:
    """The template named ``template`` (e.g. ``"report.html.jinja"``) rendered with ``context``."""
    return environment().get_template(template).render(**context)
