"""MkDocs hook: render ``demcg --help`` of every command into the CLI reference at build time.

A page that contains the marker ``<!-- demcg-cli-help -->`` gets it replaced by one section per command
(``demcg``, ``demcg info``, ``demcg fit bagnold``, ...), each with the command's plain-text help as
click prints it (the typer app's rich formatting is bypassed so the output is plain ASCII and does not
depend on the terminal). Because the help is generated from the live typer app, the reference cannot go
out of date; if the app cannot be imported the build fails.

Enabled in ``mkdocs.yml``::

    hooks:
      - docs/hooks.py
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import Any

try:  # typer >= 0.22 vendors its own click; its commands are instances of that copy's classes
    from typer import _click as click  # type: ignore[attr-defined]
except ImportError:  # pragma: no cover - older typer uses the click package
    import click  # type: ignore[no-redef]

MARKER = "<!-- demcg-cli-help -->"
WIDTH = 100


def _walk(cmd: Any, name: str, parent: Any = None) -> Iterator[tuple[str, Any]]:
    """Yield ``(full command path, context)`` for ``cmd`` and its visible sub-commands, depth first."""
    ctx = click.Context(cmd, info_name=name, parent=parent, terminal_width=WIDTH, max_content_width=WIDTH)
    ctx.ensure_object(dict)
    yield ctx.command_path, ctx
    list_commands = getattr(cmd, "list_commands", None)
    get_command = getattr(cmd, "get_command", None)
    if list_commands is None or get_command is None:
        return
    for sub_name in list_commands(ctx):
        sub = get_command(ctx, sub_name)
        if sub is None or getattr(sub, "hidden", False):
            continue
        yield from _walk(sub, sub_name, ctx)


def _plain_help(ctx: Any) -> str:
    """The help text of ``ctx.command`` as click formats it (no rich panels, no colour)."""
    formatter = click.HelpFormatter(width=WIDTH, max_width=WIDTH)
    # Command.format_help is click's own (non-rich) layout; typer's overrides only add rich panels.
    click.Command.format_help(ctx.command, ctx, formatter)
    return formatter.getvalue().rstrip()


def render_cli_reference(app: Any = None, name: str = "demcg") -> str:
    """Markdown with one section per command of the typer ``app`` (default: ``demcg.cli.app``)."""
    os.environ.setdefault("_TYPER_FORCE_DISABLE_TERMINAL", "1")
    import typer

    if app is None:
        from demcg.cli import app

    root = typer.main.get_command(app)
    parts: list[str] = []
    for path, ctx in _walk(root, name, None):
        depth = path.count(" ")
        heading = "#" * min(2 + depth, 4)
        parts.append(f"{heading} `{path}`\n\n```text\n$ {path} --help\n{_plain_help(ctx)}\n```\n")
    return "\n".join(parts)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """MkDocs event: replace the marker by the generated CLI reference."""
    if MARKER not in markdown:
        return markdown
    return markdown.replace(MARKER, render_cli_reference())
