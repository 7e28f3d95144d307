"""`wasr cache list` and `wasr cache clear`: what wasr keeps on disk (weights, conversions, backend choices)."""

from __future__ import annotations

from typing import Optional

import typer

from .app import app

cache_app = typer.Typer(no_args_is_help=True, help="List or clear what wasr keeps on disk: published weights, "
                        "networks converted for ONNX Runtime and OpenVINO, backend auto's choices (held under "
                        "$WASR_CACHE_MAX, default 4GB, least recently used removed first).")
app.add_typer(cache_app, name="cache")


@cache_app.command("list")
def list_cache() -> None:
    """Every kept entry, most recently used first: kind, model, size, what it is, its file."""
    from ..inference import cache

    found = cache.entries()
    rows = [(e.kind, e.model or "-", cache.human(e.size), e.what, str(e.key)) for e in found]
    widths = [max([len(h), *(len(r[i]) for r in rows)]) for i, h in enumerate(("kind", "model", "size", "what"))]
    for row in [("kind", "model", "size", "what", "file"), *rows]:
        typer.echo("  ".join(c.ljust(w) if i != 2 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths)))
                   + "  " + row[4])
    limit = cache.cap()
    typer.echo(f"{len(found)} entries, {cache.human(sum(e.size for e in found))}; cap "
               f"{cache.human(limit) if limit else 'none'} (${cache.MAX_VARIABLE}); folder {cache.cache_folder()}")


@cache_app.command()
def clear(model: Optional[str] = typer.Option(None, help="only this model's entries (a registered name)")) -> None:
    """Remove every kept entry, or one model's."""
    from ..inference import cache

    removed = cache.clear(model)
    typer.echo(f"removed {len(removed)} entries ({cache.human(sum(e.size for e in removed))})"
               + (f" of {model}" if model else ""))
