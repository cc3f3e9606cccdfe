"""Placeholder filled by the analysis work: comparison tables of bags."""


def comparison_table(bags) -> str:
    """Peak and Wk-weighted RMS vertical acceleration per body segment, side by side."""
    import numpy as np

    from .analysis.iso2631 import weight
    from .analysis.rundata import load_run

    runs = [load_run(b) for b in bags]
    model = runs[0].model()
    header = "| segment | " + " | ".join(f"{r.label} peak m/s^2 | {r.label} a_w m/s^2" for r in runs) + " |"
    rows = [header, "|" + "---|" * (1 + 2 * len(runs))]
    for body in model.bodies:
        cells = []
        for r in runs:
            a = r.output(f"{body.name}.z.acc")
            aw = weight(a, r.rate_hz, "Wk")
            cells += [f"{np.max(np.abs(a)):.4g}", f"{np.sqrt(np.mean(aw * aw)):.4g}"]
        rows.append(f"| {body.label} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def add_analysis_commands(sub) -> None:
    """Registered by the analysis work (analyse, report)."""
