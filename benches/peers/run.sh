#!/usr/bin/env bash
# The README's peer table, measured in one run on this machine: installs FilterPy
# (pip, into target/peers-venv), runs estim's named criterion benches, then FilterPy's
# equivalents, and prints the table. Run from anywhere: benches/peers/run.sh
# Run it on a quiet machine: both sides are wall-clock medians.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$root"
venv="$root/target/peers-venv"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/pip" install --quiet -r benches/peers/requirements.txt
cargo bench --bench ins15 -- --warm-up-time 1 --measurement-time 3 --noplot \
    '^(ins15/(predict|zupt_update|heading_update)|ins15_parts/mechanization|ukf/ins15_step|iekf/ins15_zupt_update|dense/ins15_predict)$'
cargo bench --bench pipeline -- --noplot
"$venv/bin/python" benches/peers/filterpy_ins15.py > target/peers-filterpy.json
"$venv/bin/python" benches/peers/table.py target/criterion target/peers-filterpy.json
