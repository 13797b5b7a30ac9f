"""Plain-text tables for people: what the command line and the terminal report print."""

__all__ = ["format_table"]


def format_table(rows, headers=("quantity", "value")):
    """Plain aligned text table (no trailing spaces)."""
    rows = [[str(c) for c in r] for r in rows]
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    line = "  ".join(h.ljust(w) for h, w in zip(headers, widths))
    out = [line, "  ".join("-" * w for w in widths)]
    out += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(line.rstrip() for line in out)
