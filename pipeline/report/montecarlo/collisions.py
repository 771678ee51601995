"""The collisions of each plant beyond those of the own plant, with the reasons they have."""

from pipeline.report.format import ci, fmt, table
from pipeline.report.montecarlo.plants import answers_gap, human_of


def collisions_above_own(res, settings, correlation, reference="own"):
    """Every scenario, plant and controller whose collision rate exceeds the same controller's under ``reference``
    (the controller's own model as the human), each with what the data says of it.

    ``correlation`` is ``{plant: AR(1) coefficient of its human's deviation}``.  A pair is put down to
    ``prediction`` when the controller predicts a spacing response (``spacing_prediction``) that the plant's
    velocity-only human does not have and the same controller collides no more often than under ``reference``
    under every plant whose human answers the gap; to ``persistence`` when the plant's deviation is more
    correlated than the reference's; otherwise ``unexplained``.  Returns ``[(scenario, plant, controller,
    rate, reference rate, reason)]``.
    """
    if reference not in settings.plants:
        return []
    variants = settings.closed_loop.variants
    predicts_gap = {c for c in settings.controllers if (variants.get(c) or {}).get("spacing_prediction")}
    gap_plants = [p for p, d in settings.plants.items() if answers_gap(d)]
    rows = []
    for sc in settings.scenarios:
        own = res[sc][reference]
        for pl, d in settings.plants.items():
            if pl == reference:
                continue
            for c in settings.controllers:
                rate, ref = res[sc][pl][c]["collision_rate"], own[c]["collision_rate"]
                if rate["value"] <= ref["value"]:
                    continue
                if (c in predicts_gap and not answers_gap(d) and gap_plants
                        and all(res[sc][g][c]["collision_rate"]["value"] <= ref["value"] for g in gap_plants)):
                    reason = "prediction"
                elif correlation.get(pl, 0.0) > correlation.get(reference, 0.0):
                    reason = "persistence"
                else:
                    reason = "unexplained"
                rows.append((sc, pl, c, rate, ref, reason))
    return rows


REASONS = {
    "prediction": "its prediction has the human answer the gap; this human never does (velocity only), and under "
                  "every human who answers the gap the same controller collides no more often than under `own`",
    "persistence": "this human's deviation persists (AR(1) correlation above `own`'s): a human faster than the "
                   "model stays faster for seconds",
    "unexplained": "neither: a controller that is unsafe against this human",
}


def collisions_section(res, settings, correlation, reference="own"):
    """The subsection that lists every plant and controller colliding more often than under ``reference`` and says
    from the data why (:func:`collisions_above_own`): so that no such rate is left for the reader to explain."""
    if reference not in settings.plants:
        return []
    rows = collisions_above_own(res, settings, correlation, reference)
    head = ["### Which plants collide more often than the controller's own human?", ""]
    if not rows:
        return head + [f"**Answer:** none: under every plant each controller collides no more often than under "
                       f"`{reference}`.", ""]
    count = {r: sum(1 for row in rows if row[5] == r) for r in REASONS}
    answer = ("**Answer:** " + f"{len(rows)} scenario x plant x controller cases collide more often than under "
              f"`{reference}`: " + "; ".join(f"{n} by {r} ({REASONS[r]})" for r, n in count.items() if n) + ".")
    table_rows = [[sc, f"`{pl}` ({human_of(settings.plants, pl)}, correlation {fmt(correlation.get(pl), 3)})", f"`{c}`",
                   ci(rate, 1, pct=True), ci(ref, 1, pct=True), reason] for sc, pl, c, rate, ref, reason in rows]
    return head + [answer, "", table(["scenario", "plant", "controller", "collision rate",
                                      f"under `{reference}`", "why"], table_rows), ""]
