#!/usr/bin/env bash
# The flagship table (README "Flagship", docs/FLAGSHIP.md): an ensemble of
# the shipped scene over bed seeds on beds prepared on the run footprint
# (preset `footprint`), then one Markdown row per seed and the mean with
# its 95 % interval, from the ensemble's ensemble.csv and summary.json.
#
#   scripts/flagship-table.sh [OUTPUT_FOLDER [SEEDS [COSIM_RUN_OPTION ...]]]
#
# OUTPUT_FOLDER (default runs/flagship-table) must be new or empty; SEEDS
# as `cosim run --seeds` takes them (default 1..16); further arguments go
# to `cosim run` (e.g. `--set bed.cache_dir=DIR`). Beds are cached in
# .beds/, so a second call runs the seeds only. COSIM names the binary
# (default: target/release/cosim, built first if missing).
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-runs/flagship-table}"
seeds="${2:-1..16}"
shift $(( $# < 2 ? $# : 2 ))
cosim="${COSIM:-target/release/cosim}"
if [ -z "${COSIM:-}" ] && [ ! -x "$cosim" ]; then
    cargo build --release --bin cosim
fi
command -v python3 >/dev/null || { echo "python3 is required to format the table" >&2; exit 1; }
start=$(date +%s)
"$cosim" run configs/hemisphere_drop.toml --preset footprint --seeds "$seeds" -o "$out" "$@"
echo "wall time of the ensemble: $(( $(date +%s) - start )) s"
python3 - "$out" <<'EOF'
import csv, json, sys

out = sys.argv[1]
summary = json.load(open(f"{out}/summary.json"))
ref = summary["reference_peak_g"]
rows = [r for r in csv.DictReader(open(f"{out}/ensemble.csv")) if r["status"] == "completed"]
print()
print("| seed | peak [g] | vs 1195 g | pulse [ms] | penetration [m] | rebound [m/s] | interior packing | settle friction | bed + run [s] |")
print("|---|---|---|---|---|---|---|---|---|")
for r in rows:
    peak = float(r["peak_deceleration_g"])
    print(
        f"| {r['seed']} | {peak:.2f} | {100 * (peak / ref - 1):+.1f} % "
        f"| {1e3 * float(r['impact_duration_s']):.2f} | {float(r['max_penetration_m']):.4f} "
        f"| {float(r['rebound_velocity_m_s']):.2f} | {float(r['bed_interior_packing_fraction']):.4f} "
        f"| {float(r['bed_settle_friction']):.4f} | {float(r['total_time_s']):.1f} |"
    )
m = summary["metrics"]
def band(key, scale=1.0, digits=2):
    s = m[key]
    return f"{scale * s['mean']:.{digits}f} ± {s['ci95_percent_of_mean']:.1f} %"
peak = m["peak_deceleration_g"]
lo, hi = (100 * (peak[k] / ref - 1) for k in ("ci95_low", "ci95_high"))
print(
    f"| **mean ± 95 %** (n = {peak['n']}) | **{band('peak_deceleration_g', digits=1)}** "
    f"| **{100 * (peak['mean'] / ref - 1):+.1f} % ({lo:+.1f} … {hi:+.1f} %)** "
    f"| {band('impact_duration_s', 1e3)} | {band('max_penetration_m', digits=4)} "
    f"| {band('rebound_velocity_m_s')} | | | |"
)
EOF
