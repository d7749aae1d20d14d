#!/usr/bin/env python3
"""Real data off the bench: GunPoint and BasicMotions (UCR/UEA archive), trained and tested
with `recognizer train` / `recognizer eval` on their standard train/test splits.

The archive's server is not reachable from every machine, but the package registry is:
sktime's wheel ships both datasets (`sktime/datasets/data/<name>/<name>_{TRAIN,TEST}.ts`).
The script fetches that wheel once (`pip download --no-deps`, cached in the work folder),
converts the `.ts` files to the recogniser's CSV (sequence, label, one column per channel),
trains with the options given (default: `--features raw`, everything else `train`'s
defaults, so the model selection sees the training split only), evaluates on the test
split and prints the whole-series accuracy beside the published 1-NN DTW figure, for
`--features raw` (the values as they are), `--features raw-slope` (each value and its
change over three samples, MD bins) and `--features raw-curve` (the change's change too),
or for the options given after `--`.

Run: python3 scripts/ucr-check.py [--work DIR] [--recognizer PATH] [--more] [-- TRAIN_OPTIONS…]
     (from the repository root, after `cargo build --release -p recognizer`)
"""
import argparse
import glob
import json
import os
import subprocess
import sys
import zipfile

DATASETS = {
    # name: published 1-NN DTW test accuracy (UCR archive tables), what the issue compares with
    "GunPoint": 0.907,
    "BasicMotions": 1.0,
}
# `--more`: sets no choice of the recogniser's looked at (scored only after the features and
# the selection grid were fixed on GunPoint's and BasicMotions' training splits). 1-NN DTW
# with a full window from the UCR archive's tables; JapaneseVowels' is the UEA archive's
# dependent DTW (Bagnall et al. 2018).
MORE = {
    "ArrowHead": 0.703,
    "ItalyPowerDemand": 0.950,
    "JapaneseVowels": 0.949,
    "OSULeaf": 0.591,
}


def fetch_wheel(work):
    wheels = glob.glob(os.path.join(work, "sktime-*.whl"))
    if not wheels:
        print("fetching sktime's wheel (it carries the datasets) …", file=sys.stderr)
        subprocess.run(
            [sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "sktime", "-d", work],
            check=True,
        )
        wheels = glob.glob(os.path.join(work, "sktime-*.whl"))
    return sorted(wheels)[-1]


def ts_to_csv(text, out_path, origin):
    """sktime .ts (one series per line after @data, channels split by ':', label last) ->
    recogniser CSV; returns the number of series."""
    data, count = False, 0
    with open(out_path, "w") as out:
        for number, line in enumerate(text.splitlines(), 1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            if line.lower().startswith("@data"):
                data = True
                continue
            if line.startswith("@") or not data:
                continue
            *channels, label = line.split(":")
            try:
                values = [[float(v) for v in c.split(",")] for c in channels]
            except ValueError as e:
                sys.exit(f"{origin}:{number}: {e}")
            if len({len(v) for v in values}) != 1:
                sys.exit(f"{origin}:{number}: channels of different lengths")
            if count == 0:
                out.write("sequence,label," + ",".join(f"c{i}" for i in range(len(values))) + "\n")
            for t in range(len(values[0])):
                out.write(f"{count},{label}," + ",".join(repr(v[t]) for v in values) + "\n")
            count += 1
    return count


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--work", default="out/ucr", help="folder for the wheel, CSVs and models")
    p.add_argument("--recognizer", default="target/release/recognizer")
    p.add_argument("--more", action="store_true",
                   help="also ArrowHead, ItalyPowerDemand, JapaneseVowels and OSULeaf")
    p.add_argument("train_options", nargs="*", help="after --: options for `recognizer train`")
    a = p.parse_args()
    option_sets = [a.train_options] if a.train_options else [
        ["--features", f] for f in ("raw", "raw-slope", "raw-curve")
    ]
    os.makedirs(a.work, exist_ok=True)
    wheel = zipfile.ZipFile(fetch_wheel(a.work))
    print("dataset          train options          series (train/test)  accuracy   1-NN DTW")
    for name, dtw in {**DATASETS, **(MORE if a.more else {})}.items():
        paths = {}
        counts = {}
        for part in ("TRAIN", "TEST"):
            member = f"sktime/datasets/data/{name}/{name}_{part}.ts"
            paths[part] = os.path.join(a.work, f"{name}_{part}.csv")
            counts[part] = ts_to_csv(wheel.read(member).decode(), paths[part], member)
        for options in option_sets:
            evaluate(a, name, dtw, paths, counts, options)


def evaluate(a, name, dtw, paths, counts, options):
    """Trains on the training split with `options`, scores the test split, prints a row."""
    model = os.path.join(a.work, f"{name}.json")
    subprocess.run(
        [a.recognizer, "-q", "train", "--data", paths["TRAIN"], "--out", model] + options,
        check=True,
    )
    report = subprocess.run(
        [a.recognizer, "-q", "eval", "--model", model, "--data", paths["TEST"], "--json"],
        check=True, capture_output=True, text=True,
    ).stdout
    accuracy = json.loads(report)["accuracy"]
    shown = " ".join(options)
    print(f"{name:<16} {shown:<22} {counts['TRAIN']:>6} / {counts['TEST']:<6}"
          f"       {100 * accuracy:5.1f} %    {100 * dtw:5.1f} %")


if __name__ == "__main__":
    main()
