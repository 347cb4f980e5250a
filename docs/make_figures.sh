#!/usr/bin/env bash
# Regenerate the figures in docs/figures/ (README and docs pages) from scratch.
#
#   docs/make_figures.sh                                  # with securetrack installed
#   SECURETRACK="python -m securetrack_cli" docs/make_figures.sh   # from a source checkout
#
# Steps (run from the repository root, whatever the current directory):
#   1. securetrack sweep      the paper's Fig. 2 scenario   -> results/paper-fig2.h5
#   2. securetrack simulate   optimal vs camera vs gps, alpha = 0.2, D = 0
#                                                           -> results/sim-a0.2-D0.h5
#   3. securetrack plot       both files                    -> docs/figures/*.png (150 dpi)
# The sweep reuses results/.cache, so reruns are fast; `plot` only reads the files.
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
read -r -a ST <<< "${SECURETRACK:-securetrack}"
export MPLBACKEND=Agg

SWEEP=results/paper-fig2.h5
SIM=results/sim-a0.2-D0.h5
FIGURES=docs/figures

"${ST[@]}" sweep -o "$SWEEP"
"${ST[@]}" simulate --policy optimal --policy camera --policy gps --alpha 0.2 --wait 0 -o "$SIM"
"${ST[@]}" plot "$SWEEP" -o "$FIGURES" --format png --dpi 150
"${ST[@]}" plot "$SIM" -o "$FIGURES" --format png --dpi 150

# 4. Beyond the paper: the paper's physics with a bursty jammer of memory c = 0, 0.5, 0.9 at
#    the same average jam rate alpha (p, q, alpha in steps of 0.02) -> docs/figures/burstiness.png
BURST=()
for c in 0.0 0.5 0.9; do
  cfg="results/burst-c$c.yaml"
  cat > "$cfg" <<YAML
name: burst-c$c
wait: [0, 1, 2]
alpha: {start: 0.0, stop: 1.0, step: 0.02}
grid:
  p: {start: 0.0, stop: 1.0, step: 0.02}
  q: {start: 0.0, stop: 1.0, step: 0.02}
attack: {model: bursty, correlation: $c}
YAML
  "${ST[@]}" sweep "$cfg" -o "results/burst-c$c.h5" -q
  BURST+=("results/burst-c$c.h5")
done
PYTHON="${PYTHON:-python3}"
"$PYTHON" docs/plot_burstiness.py "$FIGURES/burstiness.png" "${BURST[@]}"
