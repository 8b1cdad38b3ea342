#!/usr/bin/python3
"""Opens a dataset built by `seereach dataset build` with Debian's h5py and
numpy alone and checks its layout: shapes, dtypes, split disjointness by
bunch, soft targets summing to 1, and frames equal to a direct render of the
same state (re-simulated by the replay tool). Also: a foreign HDF5 file is
refused by `seereach dataset info`."""

import argparse
import json
import os
import subprocess
import sys
import tempfile

import h5py
import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seereach", required=True)
    ap.add_argument("--replay", required=True)
    ap.add_argument("--config", required=True)
    args = ap.parse_args()
    failures = []

    def check(cond, what):
        if not cond:
            failures.append(what)
            print("FAIL:", what, file=sys.stderr)

    with tempfile.TemporaryDirectory(prefix="seereach-h5py-") as tmp:
        out = os.path.join(tmp, "smoke.h5")
        subprocess.run([args.seereach, "dataset", "build", "--config", args.config, "--out", out, "--threads", "2"],
                       check=True, stdout=subprocess.DEVNULL)
        with h5py.File(out, "r") as f:
            meta = json.loads(f["meta"].attrs["info"])
            check(meta["format"] == "seereach.dataset", "meta format")
            features = meta["features"]
            h, w = meta["config"]["observation"]["height"], meta["config"]["observation"]["width"]
            chunk = meta["config"]["action_chunk"]
            demos = sorted(f["data"].keys(), key=lambda n: int(n.split("_")[1]))
            check(len(demos) == meta["total_episodes"], "demo count equals meta total_episodes")
            check(json.loads(f["data"].attrs["env_args"])["env_name"] == "seereach.harvest", "env_args")
            total = 0
            bunch_split = {}
            for name in demos:
                g = f["data"][name]
                t = g.attrs["num_samples"]
                total += t
                rgb, depth = g["obs/rgb"], g["obs/depth_mm"]
                check(rgb.dtype == np.uint8 and rgb.shape == (t, h, w, 3), f"{name} rgb shape/dtype")
                check(depth.dtype == np.uint16 and depth.shape == (t, h, w), f"{name} depth shape/dtype")
                check(rgb.compression == "gzip" and rgb.shuffle and rgb.chunks is not None, f"{name} rgb compressed")
                for key, feat in features.items():
                    ds = g[key]
                    rows = g.attrs["num_fast_ticks"] if key.startswith("fast/") else t
                    check(ds.dtype == np.dtype(feat["dtype"]), f"{name}/{key} dtype {ds.dtype} vs {feat['dtype']}")
                    check(ds.shape == (rows, *feat["shape"]), f"{name}/{key} shape {ds.shape}")
                target = g["sign/target"][()]
                check(np.allclose(target.sum(axis=1), 1.0, atol=1e-6), f"{name} soft targets sum to 1")
                gate = g["sign/gate_target"][()]
                check(np.allclose(gate, target[:, 0] - target[:, 1]), f"{name} gate = helps - hurts")
                check(g["actions"].shape == (t, chunk * 6), f"{name} action chunk shape")
                fast_slow = g["fast/slow_index"][()]
                check(np.all(np.diff(fast_slow) >= 0) and fast_slow[0] == 0 and fast_slow[-1] == t - 1,
                      f"{name} fast ticks refer to slow ticks in order")
                key = g.attrs["bunch_key"]
                split = g.attrs["split"]
                check(bunch_split.setdefault(key, split) == split, f"bunch {key} in two splits")
            check(total == f["data"].attrs["total"], "data total")
            masks = {k: [n.decode() for n in f["mask"][k][()]] for k in f["mask"].keys()}
            check(all(f["mask"][k].dtype.kind == "S" for k in masks), "masks are fixed-length byte strings")
            listed = [n for v in masks.values() for n in v]
            check(sorted(listed) == sorted(demos), "every demo in exactly one mask")
            for split, names in masks.items():
                for n in names:
                    check(f["data"][n].attrs["split"] == split, f"{n} mask {split} matches its attribute")
            by_split = {}
            for n in demos:
                by_split.setdefault(f["data"][n].attrs["bunch_key"], set()).add(f["data"][n].attrs["split"])
            check(all(len(s) == 1 for s in by_split.values()), "split disjointness by bunch")

            # Frames against a direct render of the same state.
            for name in (demos[0], demos[-1]):
                g = f["data"][name]
                t = g.attrs["num_samples"]
                for j in sorted({0, t // 2, t - 1}):
                    raw = os.path.join(tmp, "render.bin")
                    subprocess.run([args.replay, out, name.split("_")[1], str(j), raw], check=True)
                    buf = open(raw, "rb").read()
                    rgb = np.frombuffer(buf[: h * w * 3], dtype=np.uint8).reshape(h, w, 3)
                    depth = np.frombuffer(buf[h * w * 3:], dtype="<u2").reshape(h, w)
                    check(np.array_equal(rgb, g["obs/rgb"][j]), f"{name} tick {j} rgb equals the direct render")
                    check(np.array_equal(depth, g["obs/depth_mm"][j]), f"{name} tick {j} depth equals the direct render")

        foreign = os.path.join(tmp, "foreign.h5")
        with h5py.File(foreign, "w") as f:
            f.create_dataset("data/x", data=np.arange(4))
        r = subprocess.run([args.seereach, "dataset", "info", foreign], capture_output=True, text=True)
        check(r.returncode == 1 and "not a seereach dataset" in r.stderr, f"foreign HDF5 refused: {r.stderr!r}")

    if failures:
        print(f"{len(failures)} check(s) failed", file=sys.stderr)
        return 1
    print("h5py test: all checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
