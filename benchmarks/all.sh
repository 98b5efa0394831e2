#!/usr/bin/env bash
# Every benchmark of docs/performance.md, in one go (≈ 13 minutes on 2 cores).
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet --disable-pip-version-check -e ".[gtsam]"
echo "== baselines";      python3 benchmarks/baselines.py --repeats 7
echo "== iSAM2";          python3 benchmarks/isam2.py --seeds 3
echo "== scale";          python3 benchmarks/scale.py
echo "== fusion scaling"; cargo run --release --quiet -p ramf-core --example fusion_scaling 100
echo "== long run";       python3 benchmarks/long_run.py
