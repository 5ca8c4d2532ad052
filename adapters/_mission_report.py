"""The report of a finished mission against the simulator's ground truth: which targets it
inspected and how far off, which it missed and why, what it inspected that is no target."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["duplicates", "false_positives", "findings", "format_summary", "score"]


def score(truth: Sequence[Any], targets: Sequence[Mapping[str, Any]], *, match_m: float = 3.0,
          near_m: float = 5.0) -> list[dict[str, Any]]:
    """Match ground-truth targets to inspected ones (nearest estimate within ``match_m``);
    for each truth target the match and its error, or why it was missed.

    The error is that of the target's best estimate (``error_m``: the centre of the box fused
    from its inspection's views, where it has one) and of the position it was registered with
    from one view (``registered_error_m``).

    A missed target's ``why`` is ``never_detected`` (no target registered within ``near_m``),
    ``misclassified`` (registered near it, but only as another class) or ``given_up``
    (registered as its class and pruned or left uninspected: ``missed`` says why). An
    inspected match of another class has ``misclassified_as``.
    """
    inspected = [t for t in targets if t["status"] == "inspected"]
    out = []
    for tt in truth:
        xy = (float(tt.position[0]), float(tt.position[1]))
        cls = tt.cls.value
        best = min(inspected, key=lambda t: math.dist(xy, _where(t)), default=None)
        err = math.dist(xy, _where(best)) if best is not None else math.inf
        row: dict[str, Any] = {"truth": tt.label, "class": cls}
        if best is not None and err <= match_m:
            row.update(inspected=best["id"], error_m=err,
                       registered_error_m=math.dist(xy, best["position"][:2]))
            if best["class"] != cls:
                row["misclassified_as"] = best["class"]
            out.append(row)
            continue
        seen = [t for t in targets if math.dist(xy, t["position"][:2]) <= near_m]
        own = [t for t in seen if t["class"] == cls]
        if not seen:
            why, text = "never_detected", (f"never detected (no detection registered within "
                                           f"{near_m:g} m of it)")
        elif not own:
            classes = sorted({str(t["class"]) for t in seen})
            why = "misclassified"
            text = (f"detected but misclassified as {'/'.join(classes)} ({len(seen)} "
                    f"detection(s), e.g. {seen[0]['id']}), none inspected: "
                    f"{'; '.join(_reasons(seen))}")
        else:
            why = "given_up"
            text = (f"detected ({len(own)} detection(s), e.g. {own[0]['id']}) but not "
                    f"inspected: {'; '.join(_reasons(own))}")
        row.update(inspected=None, why=why, missed=text)
        out.append(row)
    return out


def _where(target: Mapping[str, Any]) -> tuple[float, float]:
    """The best estimate of a target's centre: the box fused from its inspection's views
    where it has one, else the position it was registered with."""
    c = target.get("centre") or target["position"]
    return (float(c[0]), float(c[1]))


def _reasons(found: Sequence[Mapping[str, Any]]) -> list[str]:
    """The reasons of the detections that were not mere duplicates of another."""
    own = [t for t in found if not str(t.get("reason") or "").startswith("within")]
    return sorted({str(t.get("reason") or t["status"]) for t in (own or found)})


def false_positives(truth: Sequence[Any], targets: Sequence[Mapping[str, Any]], *,
                    match_m: float = 3.0) -> list[dict[str, Any]]:
    """Inspected targets with no ground-truth target within ``match_m`` (inspections of
    something that is no target), with the nearest truth target and its distance."""
    out = []
    for t in targets:
        if t["status"] != "inspected":
            continue
        xy = _where(t)
        near = min(truth, key=lambda tt: math.dist(xy, tt.position[:2]), default=None)
        d = math.dist(xy, near.position[:2]) if near is not None else math.inf
        if d > match_m:
            out.append({"id": t["id"], "class": t["class"], "position": t["position"],
                        "nearest_truth": None if near is None else near.label,
                        "distance_m": d if math.isfinite(d) else None})
    return out


def duplicates(truth: Sequence[Any], targets: Sequence[Mapping[str, Any]],
               rows: Sequence[Mapping[str, Any]], *, match_m: float = 3.0
               ) -> list[dict[str, Any]]:
    """Inspected targets that are a second inspection of a ground-truth target another
    inspected target already matches (e.g. one car registered once as a car and once as a
    truck, from positions far enough apart to escape pruning)."""
    matched = {r["inspected"]: r["truth"] for r in rows if r["inspected"] is not None}
    fps = {f["id"] for f in false_positives(truth, targets, match_m=match_m)}
    out = []
    for t in targets:
        if t["status"] != "inspected" or t["id"] in matched or t["id"] in fps:
            continue
        xy = _where(t)
        near = min(truth, key=lambda tt: math.dist(xy, tt.position[:2]))
        first = next((k for k, v in matched.items() if v == near.label), None)
        out.append({"id": t["id"], "class": t["class"], "truth": near.label,
                    "distance_m": math.dist(xy, near.position[:2]), "duplicate_of": first})
    return out


def findings(truth: Sequence[Any], targets: Sequence[Mapping[str, Any]],
              rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """What the mission missed and why, and what it found that is not there."""
    far = [t for t in targets
           if all(math.dist(t["position"][:2], tt.position[:2]) > 5.0 for tt in truth)]
    return {
        "missed": [{"truth": r["truth"], "class": r["class"], "why": r["why"],
                    "reason": r["missed"]} for r in rows if r["inspected"] is None],
        "misclassified": [{"truth": r["truth"], "class": r["class"], "inspected": r["inspected"],
                           "as": r["misclassified_as"]} for r in rows
                          if r.get("misclassified_as")],
        "false_positives": false_positives(truth, targets),
        "duplicates": duplicates(truth, targets, rows),
        "false_detections": len(far),
    }


def format_summary(report: Mapping[str, Any]) -> str:
    """The human summary of a finished mission."""
    lines = [f"mission {report['mission']}  {report['scenario']} seed {report['seed']}  "
             f"robot {report['robot']}  wall {report['wall_s']:.1f} s  mission "
             f"{report['mission_s']:.1f} s  frames {report['frames']}"]
    inspected = [t for t in report["targets"] if t["status"] == "inspected"]
    lines.append(f"inspected {len(inspected)} target(s):")
    for t in inspected:
        x, y, z = t.get("centre") or t["position"]
        box = ""
        if t.get("extent"):
            box = " box {:.1f}x{:.1f}x{:.1f} m".format(*t["extent"])
        mesh = f", mesh {t['vertices']} vertices" if t.get("mesh") else ""
        lines.append(f"  Target-I-{t['id']:<10} {t['class']:<6} at ({x:7.2f}, {y:7.2f}, "
                     f"{z:5.2f}){box}  {t['levels']} level(s), {t['poses']} poses, "
                     f"{t['features']} features{mesh}")
    for row in report["score"]:
        if row["inspected"] is None:
            lines.append(f"  missed {row['truth']}: {row['missed']}")
        else:
            wrong = (f", classified {row['misclassified_as']}"
                     if row.get("misclassified_as") else "")
            lines.append(f"  {row['truth']} -> {row['inspected']} ({row['error_m']:.2f} m"
                         f"{wrong})")
    for fp in report.get("false_positives", []):
        where = (f"{fp['distance_m']:.1f} m from {fp['nearest_truth']}"
                 if fp["nearest_truth"] is not None else "no target in the scenario")
        lines.append(f"  false positive {fp['id']} ({fp['class']}): inspected, but no target "
                     f"is there ({where})")
    for dup in report.get("duplicates", []):
        lines.append(f"  duplicate {dup['id']} ({dup['class']}): a second inspection of "
                     f"{dup['truth']} ({dup['distance_m']:.2f} m), already inspected as "
                     f"{dup['duplicate_of']}")
    if "false_detections" in report:
        lines.append(f"  {report['false_detections']} detection(s) registered more than 5 m "
                     "from every target")
    meshes = report.get("meshes") or {}
    if meshes:
        named = sum(1 for m in meshes.values() if m)
        lines.append(f"  meshes: {named} of {len(meshes)} inspected target(s) in "
                     f"{report.get('dir', 'DIR')}/meshes/<target>.ply")
    for q in report["queries"]:
        lines.append(f"  {q['table_row']}  reached={q['reached']}")
    return "\n".join(lines)
