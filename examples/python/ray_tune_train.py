#!/usr/bin/env python3
"""Ray Tune sweeping the Rust trainer's hyperparameters: every trial is one `aerodash train` run.

Each trial runs the `aerodash` binary (`aerodash --threads 1 train --config CONFIG --set ... --out
TRIAL_DIR/run`, one CPU per trial) with the trial's values as `--set` overrides, and reports every
row of the run's `metrics.csv` to Tune as it is written (so schedulers such as ASHA can stop
trials early). The config file is read here, on the driver, and handed to the trials as text: a
node needs only the binary.

On one machine Ray starts locally; on a cluster the same command runs unchanged, with the address
of the cluster in `--address` or `RAY_ADDRESS` (or `ray job submit -- python3 ...`), provided
every node has the binary at the path given by `--aerodash` (docs/PYTHON.md).

Usage: python3 examples/python/ray_tune_train.py [--aerodash PATH] [--steps 200000]
       [--lr 3e-4 5e-4 1e-3] [--set key=value ...] [--address auto]
Needs `pip install "ray[tune]"`.
"""

import argparse
import csv
import math
import os
import pathlib
import shutil
import subprocess
import time

import ray
from ray import tune

ROOT = pathlib.Path(__file__).resolve().parents[2]


def metric_rows(path: pathlib.Path, done: int) -> list[dict]:
    """The complete rows of `metrics.csv` after the first `done`, as numbers."""
    if not path.exists():
        return []
    with path.open() as f:
        text = f.read()
    lines = text.splitlines()[: text.count("\n")]  # only lines ended by a newline
    rows = list(csv.DictReader(lines))
    return [{k: float(v) for k, v in r.items() if v not in ("", None)} for r in rows[done:]]


def trial(params: dict) -> None:
    """One `aerodash train` run with `params["set"]` and the swept values; reports each iteration."""
    out = pathlib.Path(tune.get_context().get_trial_dir()) / "run"
    out.parent.mkdir(parents=True, exist_ok=True)
    config = out.parent / "config.toml"
    config.write_text(params["config_toml"])
    sets = list(params["set"]) + [f"ppo.lr_start={params['lr_start']}", f"ppo.total_env_steps={params['steps']}"]
    cmd = [params["aerodash"], "--threads", "1", "train", "--config", str(config), "--out", str(out)]
    for s in sets:
        cmd += ["--set", s]
    log = (out.parent / "train.log").open("w")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
    reported = 0
    while True:
        finished = proc.poll() is not None
        for row in metric_rows(out / "metrics.csv", reported):
            reported += 1
            ret = row.get("ep_return_mean", math.nan)
            tune.report({**row, "ep_return_mean": ret if math.isfinite(ret) else -1e9})
        if finished:
            break
        time.sleep(0.5)
    if proc.returncode != 0:
        raise RuntimeError(f"aerodash train failed ({proc.returncode}); see {out.parent / 'train.log'}")
    if reported == 0:
        raise RuntimeError("aerodash train wrote no metrics")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    default_bin = shutil.which("aerodash") or str(ROOT / "target/release/aerodash")
    ap.add_argument("--aerodash", default=default_bin, help="the aerodash binary (on every node)")
    ap.add_argument("--config", default=str(ROOT / "configs/default.toml"))
    ap.add_argument("--steps", type=int, default=200_000, help="ppo.total_env_steps of each trial")
    ap.add_argument("--lr", type=float, nargs="+", default=[3e-4, 1e-3], help="ppo.lr_start values (grid)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an override for every trial, as aerodash's --set")
    ap.add_argument("--address", default=None, help="Ray cluster address (default: RAY_ADDRESS, else local)")
    ap.add_argument("--storage", default=str(ROOT / "runs/tune"), help="where Tune keeps the trials")
    args = ap.parse_args()
    ray.init(address=args.address or os.environ.get("RAY_ADDRESS"), include_dashboard=False)
    space = {
        "lr_start": tune.grid_search(args.lr),
        "aerodash": str(pathlib.Path(args.aerodash).resolve()),
        "config_toml": pathlib.Path(args.config).read_text(),
        "set": args.set,
        "steps": args.steps,
    }
    tuner = tune.Tuner(
        tune.with_resources(trial, {"cpu": 1}),
        param_space=space,
        tune_config=tune.TuneConfig(metric="ep_return_mean", mode="max"),
        run_config=tune.RunConfig(storage_path=str(pathlib.Path(args.storage).resolve()), name="aerodash_train",
                                  verbose=0),
    )
    results = tuner.fit()
    if results.errors:
        raise SystemExit(f"{len(results.errors)} trials failed: {results.errors[0]}")
    for r in sorted(results, key=lambda r: r.config["lr_start"]):
        m = r.metrics
        print(f"lr_start {r.config['lr_start']:g}: {int(m['env_steps'])} steps, "
              f"return {m['ep_return_mean']:.3f}, stage {int(m['stage'])}, final error RMS {m['final_err_rmse_m']:.2f} m")
    best = results.get_best_result()
    print(f"best lr_start: {best.config['lr_start']:g} (run dir {best.path}/run)")


if __name__ == "__main__":
    main()
