"""``fracsync setup``'s file against the hand-tuned configuration, over a held-out population.

For each pair (the tutorial's Chen/Lu plant, Examples 1 and 2, and a delayed fractional
Lorenz master with a delayed fractional Rossler slave that no one tuned), derive a set-up from
the hand-tuned file (:func:`fracsync.experiments.setup.derive_setup`), then compare the two
with ``fracsync compare``'s paired statistics on 12 seeded initial states (root seed 2, not
used by setup: its stabilised probe starts from the file's own state and from 4 draws of the
same population with root seed 101, ``--tuning-draws``; its adaptation-rate probes from the
file's state only). Reported: steady RMS of every error over the window, the geometric-mean
ratio setup / hand-tuned and the mean paired relative difference with its 95 % interval.

    PYTHONPATH=src:docs/examples:tests/experiments/data \\
        python benchmarks/setup_vs_hand.py --out results/setup_vs_hand --workers 2

``--partition per-input`` measures setup's per-input MFs; ``--tuning-draws 0`` and
``--cover-factor 8`` the alternatives docs/own_plant.md reports.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent

#: Root seed of the tuning draws setup may see (the held-out population's is 2).
TUNING_SEED = 101

PAIRS = {
    "tutorial": {
        "t_final": 5.0,
        "master_x0": [0.2, 0.5, 0.3],
        "window": [0.5, 5.0],
        "population": {
            "master.params.x0": {"uniform": [[0.0, 0.4], [0.3, 0.7], [0.1, 0.5]]},
            "plant.params.x0": {"uniform": [[-11.0, -7.0], [-7.0, -3.0], [12.0, 16.0]]},
        },
    },
    "lorenz_rossler": {
        "file": ROOT / "tests/experiments/data/lorenz_rossler.toml",
        "t_final": 5.0,
        "master_x0": [1.0, 2.0, 20.0],
        "window": [0.5, 5.0],
        "population": {
            "master.params.x0": {"uniform": [[-2.0, 4.0], [-1.0, 5.0], [15.0, 25.0]]},
            "plant.params.x0": {"uniform": [[0.0, 4.0], [-5.0, -1.0], [0.0, 2.0]]},
        },
    },
    "example1": {
        "text": 'experiment = "example1"\n',
        "t_final": 10.0,
        "window": [2.0, 10.0],
        "population": {
            "master.params.x0": {"uniform": [[-0.5, 0.5], [-1.0, 1.0]]},
            "plant.params.x0": {"uniform": [[-0.5, 0.5], [-1.0, 1.0]]},
        },
    },
    "example2": {
        "text": 'experiment = "example2"\n',
        "t_final": 10.0,
        "window": [2.0, 10.0],
        "population": {
            "master.params.x0": {"uniform": [[-0.4, 0.6], [3.5, 4.5], [0.0, 1.0]]},
            "plant.params.x0": {"uniform": [[0.2, 2.2], [1.4, 3.4], [10.0, 12.0]]},
        },
    },
}


def _tutorial_toml() -> str:
    text = (ROOT / "docs/tutorial.md").read_text()
    start = text.index("<!-- file: my_chen.toml -->")
    body = text[start:].split("```toml\n", 1)[1].split("```", 1)[0]
    return body


def main() -> None:
    from fracsync.experiments.compare import run_compare
    from fracsync.experiments.registry import set_path
    from fracsync.experiments.setup import derive_setup

    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("results/setup_vs_hand"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", nargs="*", default=list(PAIRS))
    ap.add_argument("--n", type=int, default=12)
    ap.add_argument(
        "--tuning-draws",
        type=int,
        default=4,
        help="initial states of the tuning population (root seed 101) setup's stabilised "
        "probe also starts from (0: the file's own state only)",
    )
    ap.add_argument(
        "--partition",
        choices=("shared", "per-input"),
        default="shared",
        help="setup's MF partition of f_hat (derive_setup's partition)",
    )
    ap.add_argument(
        "--cover-factor",
        type=float,
        default=None,
        help="stabilised probe / adaptation probe length (default: setup's COVER_FACTOR)",
    )
    args = ap.parse_args()
    if args.cover_factor is not None:
        import fracsync.experiments.setup as setup_module

        setup_module.COVER_FACTOR = args.cover_factor
    tmp = Path(tempfile.mkdtemp(prefix="setup_vs_hand_"))
    for name in args.only:
        pair = PAIRS[name]
        if name == "tutorial":
            src = ROOT / "docs/examples/_setup_vs_hand_tutorial.toml"
            src.write_text(_tutorial_toml())
        elif "text" in pair:
            src = tmp / f"{name}.toml"
            src.write_text(str(pair["text"]))
        else:
            src = Path(str(pair["file"]))
        if "master_x0" in pair:  # the file leaves the master's x0 to its class: state it
            text, x0 = src.read_text(), f"x0 = {list(pair['master_x0'])}\n"
            if "\n[master.params]\n" in text:  # the table's header line, not a comment
                text = text.replace("\n[master.params]\n", "\n[master.params]\n" + x0, 1)
            else:
                text += "\n[master.params]\n" + x0
            if name == "tutorial":
                src.unlink()
            src = src.with_name(f"_setup_vs_hand_{name}.toml")  # beside it: its imports
            src.write_text(text)
        try:
            drawn = None
            if args.tuning_draws:
                drawn = {
                    "population": pair["population"],
                    "root_seed": TUNING_SEED,
                    "n": args.tuning_draws,
                    "source": "the tuning population",
                }
            setup = derive_setup(src, initial_states=drawn, partition=args.partition)
            derived: dict[str, Any] = {}  # the derived [controller] values, as nested tables
            for d in setup.derived:
                set_path(derived, d.key.split(".", 1)[1], d.value)
            print(f"== {name}: setup derived {derived}", flush=True)
            common = {
                "run": {"t_final": pair["t_final"], "memory": "fast"},
                "controller": {"estimator": {"memory": "fast"}},
            }
            spec = {
                "name": f"{name}: setup vs hand-tuned",
                "base": str(src),
                "root_seed": 2,
                "window": pair["window"],
                "metrics": ["win_rms_e*", "win_max_e*", "peak_u*"],
                "common": common,
                "variants": {"hand": {}, "setup": {"controller": derived}},
                "population": {"name": f"{name}-heldout", "n": args.n, **pair["population"]},
                "comparisons": [{"a": "hand", "b": "setup", "claim": f"{name}: setup vs hand"}],
            }
            res = run_compare(
                spec,
                args.out / name,
                workers=args.workers,
                progress=False,
                figures=False,
                force=True,
            )
            for r in res.rows:
                print(
                    f"{name:15s} {r['metric']:12s} hand {r['mean_a']:.4g} setup {r['mean_b']:.4g} "
                    f"ratio {r['ratio']:.3g} d {100 * r['mean_rel_diff']:+.1f} % "
                    f"[{100 * r['ci_low']:+.1f}, {100 * r['ci_high']:+.1f}] n {r['n']} "
                    f"excl {r['n_excluded']} {r['verdict']}",
                    flush=True,
                )
        finally:  # the files written beside the hand-tuned ones go
            if src.name.startswith("_setup_vs_hand_"):
                src.unlink()


if __name__ == "__main__":
    main()
