#!/usr/bin/env bash
# Regenerate the README figures in docs/figures/ from scratch.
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
