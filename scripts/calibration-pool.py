#!/usr/bin/env python3
"""Pools the per-session results of scripts/calibration-seeds.

    calibration-pool.py SETTING:DIR ...

Each DIR holds session/ (with ground_truth.json and its provenance), recon/
(reconstruction.json), eval.json (`seereach evaluate --json`) and one or more
NAME-audit/ directories (`seereach audit`: labels.csv with every label's
probabilities, hard label, bands and true sign). Labels are pooled per
(setting, NAME); ECE uses 15 equal-mass bins with the audit's tie rule
(docs/audit.md), so one session's pooled figures equal its audit's.
Intervals: 95 % percentile bootstrap over sessions (1000 resamples, seed 1).
Python's standard library only.
"""
import csv
import json
import math
import os
import random
import sys

BINS = 15
CHI2_3_95 = 7.814727903251178
RESAMPLES = 1000
CLASSES = ("+1", "-1", "0")
HARD = {"helps": "+1", "hurts": "-1", "ambiguous": "0"}


def ece(pred, hit):
    """Equal-mass ECE: rank i goes to bin floor(i B / N); a run of equal predictions stays in its first rank's bin."""
    n = len(pred)
    if n == 0:
        return float("nan")
    order = sorted(range(n), key=lambda i: pred[i])
    sums = {}
    i = 0
    while i < n:
        j = i
        while j + 1 < n and pred[order[j + 1]] == pred[order[i]]:
            j += 1
        b = i * BINS // n
        s = sums.setdefault(b, [0, 0.0, 0.0])
        for k in range(i, j + 1):
            s[0] += 1
            s[1] += pred[order[k]]
            s[2] += hit[order[k]]
        i = j + 1
    return sum(abs(p - h) for c, p, h in sums.values()) / n


def label_metrics(labels):
    out = {"n": len(labels)}
    if not labels:
        return out
    for c in CLASSES:
        out["ece " + c] = ece([l["p"][c] for l in labels], [1.0 if l["truth"] == c else 0.0 for l in labels])
    out["brier"] = sum(sum((l["p"][c] - (l["truth"] == c)) ** 2 for c in CLASSES) for l in labels) / len(labels)
    outside = [l for l in labels if not l["in_band"]]
    out["n outside"] = len(outside)
    if outside:
        out["accuracy outside"] = sum(l["hard"] == l["truth"] for l in outside) / len(outside)
    inside = [l for l in labels if l["in_band"]]
    out["n in band"] = len(inside)
    out["n in d* band"] = sum(l["in_d_star"] for l in labels)
    out["n in axis band"] = sum(l["in_axis"] for l in labels)
    if inside:
        for c in CLASSES:
            out["in-band ece " + c] = ece([l["p"][c] for l in inside], [1.0 if l["truth"] == c else 0.0 for l in inside])
        u_in = sum(l["u"] for l in inside) / len(inside)
        u_out = sum(l["u"] for l in outside) / len(outside) if outside else float("nan")
        out["mean u in band"] = u_in
        out["mean u outside"] = u_out
        if u_out > 0:
            out["u ratio"] = u_in / u_out
    return out


def session_metrics(sessions):
    """Pooled figures of a list of sessions (a bootstrap resample may repeat one)."""
    labels = [l for s in sessions for l in s["labels"]]
    out = label_metrics(labels)
    nees = [x for s in sessions for x in s["nees"]]
    if nees:
        out["NEES"] = sum(nees) / len(nees)
        out["inside 95 %"] = sum(x <= CHI2_3_95 for x in nees) / len(nees)
    se = sum(s["n_crlb"] * s["rmse"] ** 2 for s in sessions)
    st = sum(s["n_crlb"] * s["crlb"] ** 2 for s in sessions)
    if st > 0:
        out["RMSE/CRLB"] = math.sqrt(se / st)
    for cat in ("bunch", "leaf", "occluded"):
        vals = [s["sigma"][cat] for s in sessions if cat in s["sigma"]]
        if vals:
            out["sigma " + cat] = sum(vals) / len(vals)
    return out


def read_session(directory, audit):
    labels = []
    with open(os.path.join(directory, audit, "labels.csv"), newline="") as f:
        for row in csv.DictReader(f):
            if not row["true_sign"]:
                continue
            labels.append({
                "p": {"+1": float(row["p_plus"]), "-1": float(row["p_minus"]), "0": float(row["p_zero"])},
                "truth": row["true_sign"],
                "hard": HARD[row["hard_label"]],
                "u": float(row["u"]),
                "in_band": row["in_band"] == "true",
                "in_d_star": row["in_band_d_star"] == "true",
                "in_axis": row["in_band_axis"] == "true",
            })
    with open(os.path.join(directory, "eval.json")) as f:
        ev = json.load(f)
    with open(os.path.join(directory, "recon", "reconstruction.json")) as f:
        recon = json.load(f)
    with open(os.path.join(directory, "session", "session.json")) as f:
        provenance = json.load(f).get("provenance", {})
    sigma = {c: v["sigma_px"] for c, v in recon["pixel_noise"]["categories"].items()}
    return {
        "labels": labels,
        "nees": ev.get("cut_point_nees", []),
        "n_crlb": ev.get("num_cut_points_with_crlb", 0),
        "rmse": ev.get("cut_point_rmse_m", 0.0),
        "crlb": ev.get("cut_point_crlb_rmse_m", 0.0),
        "sigma": sigma,
        "true_sigma": provenance.get("noise", {}).get("keypoint_sigma_px"),
    }


def fmt(key, v):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if key.startswith("n"):
        return str(int(v))
    if key.startswith("accuracy") or key.startswith("inside"):
        return f"{100 * v:.1f} %"
    if key.startswith("sigma"):
        return f"{v:.3f}"
    return f"{v:.4f}" if abs(v) < 1 else f"{v:.3f}"


def main(argv):
    groups = {}
    for arg in argv:
        setting, directory = arg.split(":", 1)
        for entry in sorted(os.listdir(directory)):
            if entry.endswith("-audit") and os.path.isfile(os.path.join(directory, entry, "labels.csv")):
                name = entry[: -len("-audit")]
                groups.setdefault((setting, name), []).append(read_session(directory, entry))
    rng = random.Random(1)
    keys = ["n", "ece +1", "ece -1", "ece 0", "brier", "accuracy outside", "n outside", "n in band", "n in d* band",
            "n in axis band", "in-band ece +1", "in-band ece -1", "in-band ece 0", "mean u in band", "mean u outside",
            "u ratio", "NEES", "inside 95 %", "RMSE/CRLB", "sigma bunch", "sigma leaf", "sigma occluded"]
    for (setting, name), sessions in sorted(groups.items()):
        point = session_metrics(sessions)
        boots = [session_metrics([rng.choice(sessions) for _ in sessions]) for _ in range(RESAMPLES)]
        true_sigma = sorted({s["true_sigma"] for s in sessions if s["true_sigma"] is not None})
        print(f"## {setting} / {name}: {len(sessions)} sessions, true sigma_px {true_sigma}")
        print("| figure | pooled | 95 % interval |")
        print("|---|---|---|")
        for key in keys:
            if key not in point:
                continue
            vals = sorted(b[key] for b in boots if key in b and not (isinstance(b[key], float) and math.isnan(b[key])))
            interval = "–"
            if vals and not key.startswith("n"):
                lo = vals[int(0.025 * (len(vals) - 1))]
                hi = vals[int(math.ceil(0.975 * (len(vals) - 1)))]
                interval = f"{fmt(key, lo)} – {fmt(key, hi)}"
            print(f"| {key} | {fmt(key, point[key])} | {interval} |")
        print()


if __name__ == "__main__":
    main(sys.argv[1:])
