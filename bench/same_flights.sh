#!/usr/bin/env bash
# Fly the reference flights with the code of SRC_DIR into OUT_DIR, to compare two versions
# of the code flight for flight (bench/compare_flights.py):
#   bash bench/same_flights.sh /path/to/checkout-a out/a && bash bench/same_flights.sh . out/b
#   python bench/compare_flights.py out/a out/b
set -euo pipefail
SRC=$(cd "$1" && pwd); mkdir -p "$2"; OUT=$(cd "$2" && pwd)
cd "$SRC"; export PYTHONPATH="$SRC/src" MPLBACKEND=Agg
fly() { name=$1; shift; python3 -m paraswarm.cli run paper --no-compare --no-verify-pricing --out "$OUT/$name" "$@" \
        > "$OUT/$name.log" 2>&1; }
fly s1 --seed 1
fly s2 --seed 2
fly s5o3 --seed 5 --only 3
fly s3x --seed 3 --no-replan --no-correction --no-wind-observer
