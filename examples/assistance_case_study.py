"""Thesis Appendix D case study (robot_interface.adaptation): 4 operating conditions x 12 schemes,
15 reference cycles, measures (10.47)-(10.50) over the final cycle, normalised as in Table D.3,
and J (10.51). Prints our values next to the thesis's Table D.2 and checks its orderings.
Takes about a minute.

    python examples/assistance_case_study.py [--cycles 15] [--json]
"""
import json

import click

from robot_interface.adaptation import (
    CONDITIONS, MEASURES, MODES, TABLE_D2, TABLE_D3, CaseStudySettings, cost_index, run_case_study,
)


def orderings(raw):
    """The Table D.2 orderings (spec T1-T7) evaluated on a result table."""
    j = lambda m, mode, c, e: raw[(m, mode, c, e)]
    return {
        "T1 j_f linear > saturated (all rows)": all(j("j_f", md, c, 1) > j("j_f", md, c, 2) for md in MODES for c in CONDITIONS),
        "T1 j_f linear > parabolic (TM0 rows)": all(j("j_f", md, c, 1) > j("j_f", md, c, 3) for md in MODES[:2] for c in CONDITIONS),
        "T2 TM1 lowers j_f, j_e, j_x": all(j(m, f"TM1W{w}", c, e) < j(m, f"TM0W{w}", c, e)
                                          for m in ("j_f", "j_e", "j_x") for w in (0, 1) for c in CONDITIONS for e in (1, 2, 3)),
        "T3 active j_w > passive j_w (paired)": all(j("j_w", md, "A" + c[1], e) > j("j_w", md, c, e)
                                                  for md in MODES for c in ("PU", "PC") for e in (1, 2, 3)),
        "T4 W1 lowers j_w in AU, AC (linear)": all(j("j_w", f"TM{t}W1", c, 1) < j("j_w", f"TM{t}W0", c, 1)
                                                 for t in (0, 1) for c in ("AU", "AC")),
        "T5 constrained j_x < unconstrained": all(j("j_x", md, c[0] + "C", e) < j("j_x", md, c, e)
                                                for md in MODES for c in ("PU", "AU") for e in (1, 2, 3)),
        "T7 parabolic largest j_x": all(j("j_x", md, c, 3) >= max(j("j_x", md, c, 1), j("j_x", md, c, 2))
                                        for md in MODES for c in CONDITIONS),
    }


@click.command()
@click.option("--cycles", default=15, show_default=True, type=click.IntRange(1, 100))
@click.option("--json", "as_json", is_flag=True)
def main(cycles, as_json):
    raw, norm = run_case_study(settings=CaseStudySettings(cycles=cycles))
    ours, thesis = orderings(raw), orderings(TABLE_D2)
    J = {f"{md}/{c}/M{e}": cost_index(norm, md, c, e) for md in MODES for c in CONDITIONS for e in (1, 2, 3)}
    if as_json:
        click.echo(json.dumps({"raw": {"/".join(map(str, k)): v for k, v in raw.items()}, "J": J,
                               "orderings": ours, "thesis_orderings": thesis}, indent=2))
        return
    for meas in MEASURES:
        for md in MODES:
            click.echo(f"{meas} {md} ours  " + " ".join(f"{raw[(meas, md, c, e)]:7.4f}" for c in CONDITIONS for e in (1, 2, 3)))
            click.echo(f"{meas} {md} D.2   " + " ".join(f"{TABLE_D2[(meas, md, c, e)]:7.4f}" for c in CONDITIONS for e in (1, 2, 3)))
    for md in MODES:
        click.echo(f"J {md} ours  " + " ".join(f"{J[f'{md}/{c}/M{e}']:.3f}" for c in CONDITIONS for e in (1, 2, 3)))
        click.echo(f"J {md} D.3   " + " ".join(f"{cost_index(TABLE_D3, md, c, e):.3f}" for c in CONDITIONS for e in (1, 2, 3)))
    for name in ours:
        click.echo(f"{name}: ours {ours[name]}, thesis {thesis[name]}")


if __name__ == "__main__":
    main()
