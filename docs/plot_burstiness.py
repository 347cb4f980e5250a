"""Draw docs/figures/burstiness.png from sweeps that differ only in the jammer's memory c.

    python docs/plot_burstiness.py OUT.png results/burst-c0.h5 results/burst-c0.5.h5 ...

Each file is a `securetrack sweep` of the same physics and axes with `attack.correlation`
set to c (read back from the file's own config). Used by docs/make_figures.sh.
"""
import sys

import yaml

from securetrack_cli.plots.sweep import fig_burstiness
from securetrack_cli.store.files import read_sweep


def main(out: str, files: list[str]) -> None:
    results, axes = {}, None
    for path in files:
        data = read_sweep(path)
        config = yaml.safe_load(data.info.config_yaml)
        c = float((config.get("attack") or {}).get("correlation", 0.0))
        results[c] = {"J_star": data.J_star, "p_star": data.p_star, "q_star": data.q_star}
        axes = axes or (data.alpha, data.wait)
    fig = fig_burstiness(axes[0], axes[1], results)
    fig.savefig(out, dpi=150, bbox_inches="tight")
    print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
