"""The paper's qualitative findings (sec. 3-4), each checked against an experiment's tables."""

from __future__ import annotations

from typing import Any


def _share_text(v: float | None) -> str:
    return "share = n/a" if v is None else f"share = {v:.3f}"


def findings(s: dict[str, Any]) -> list[dict[str, Any]]:
    """The paper's qualitative findings, each with whether the summary ``s`` (Table 1 and
    Table 2 as ``convnav.experiment.tables.summarize`` builds them) reproduces it:
    {"finding", "reproduced" (True, False, or None when not measured), "evidence"}."""
    t1, t2 = s["table1"], s["table2"]
    out = []

    def add(text: str, holds: bool | None, evidence: str) -> None:
        out.append({"finding": text, "reproduced": holds, "evidence": evidence})

    m1 = t1.get("m1", {}).get("log_Ea", {}).get("mean")
    add("the shortest path is not convergent on average (m1 mean log E_a > 0)",
        None if m1 is None else m1 > 0,
        "m1 mean log E_a = n/a" if m1 is None else f"m1 mean log E_a = {m1:+.3f}")
    # m4b (RRT* in one reading of sec. 2.5) where it was run, beside the m4 preset
    star = ("m4", "m4b") if "m4b" in t1 else ("m4",)
    for a in ("m2", "m8"):
        for b in ("m3", *star):
            v = t2.get(a, {}).get(b)
            add(f"T-OPT {a} has the smaller E_a than {b} in most paired trials",
                None if v is None else v > 0.5, _share_text(v))
    v = t2.get("m8", {}).get("m9")
    add("the power controller beats p = 1 (m8 smaller E_a than m9 in most trials)",
        None if v is None else v > 0.5, _share_text(v))
    # Like for like: each T-OPT method against the RRT methods of its constraint class. The
    # paper compares the unconstrained and the D_a < 0 classes only: the D_m < 0 class had
    # too few successes to conclude (sec. 4).
    classes = (("unconstrained", "m2", ("m3", "m4", "m4b")),
               ("D_a < 0", "m8", ("m10", "m11", "m11b")))
    held, parts = [], []
    for label, a, bs in classes:
        ja = t1.get(a, {}).get("J_accel", {}).get("mean")
        for b in bs:
            jb = t1.get(b, {}).get("J_accel", {}).get("mean")
            if ja is None or jb is None:
                continue
            held.append(ja < jb)
            parts.append(f"{label}: {a} {ja:.3g} {'<' if ja < jb else '>='} {b} {jb:.3g}")
    add("T-OPT plans are smoother (lower mean J_accel) than the RRT ones of the same "
        "constraint class", all(held) if held else None, "; ".join(parts))
    return out


