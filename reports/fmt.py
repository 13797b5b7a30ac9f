"""One formatting function for every number a report shows (HTML and PDF alike)."""

import math

__all__ = ["fmt", "summary_table", "verdict"]


def fmt(x, digits=4):
    """A number as the reports print it: ``digits`` significant digits, 'n/a' for None/NaN."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float) and math.isinf(x):
        return "not settled" if x > 0 else "-inf"
    if isinstance(x, (int, float)):
        return f"{x:.{digits}g}"
    return str(x)


SUMMARY_HEADERS = ["gain set", "γ Theorem 2", "γ tight", "γ linear", "empirical gain (paper)",
                   "worst-case ratio", "(52) held", "min slack (52)", "max ‖e‖ moving",
                   "settling [s]"]


def verdict(row):
    c, w, p = row["certificate"], row["worst"], row["paper"]
    held = p["l2"]["theorem2"]["holds"] and p["l2"]["tight"]["holds"]
    return (f"certified {fmt(c['gamma_tight'], 3)} (Theorem 2: {fmt(c['gamma_theorem2'], 3)}), "
            f"attained {fmt(w['ratio_final'], 3)} in the worst-case run; "
            + ("(52) held along the paper scenario" if held else "(52) FAILED on the paper scenario")
            + f", using at most {fmt(100 * p['l2']['theorem2']['max_budget_used'], 3)} % of the Theorem 2 "
            f"budget and {fmt(100 * p['l2']['tight']['max_budget_used'], 3)} % of the tight one")


def summary_table(study):
    """Rows of the summary table as strings (the one source for both renderers)."""
    out = []
    for r in study.rows:
        c, p, w = r["certificate"], r["paper"], r["worst"]
        out.append([r["name"], fmt(c["gamma_theorem2"]), fmt(c["gamma_tight"]), fmt(c["gamma_linear"]),
                    fmt(p["summary"]["empirical_gain"]), fmt(w["ratio_final"]),
                    fmt(p["l2"]["theorem2"]["holds"] and p["l2"]["tight"]["holds"]),
                    fmt(min(p["l2"]["theorem2"]["min_slack"], p["l2"]["tight"]["min_slack"])),
                    fmt(p["summary"]["max_error_moving"]), fmt(p["summary"]["settling_time"], 3)])
    return SUMMARY_HEADERS, out
