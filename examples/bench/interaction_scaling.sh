#!/usr/bin/env bash
# Soft-sphere clouds at a fixed density (about 6 neighbours within h = 2 cm per particle) for
# N = 1e3 ... 1e6, timed with `motes bench --profile` on the engines asked for, so the table
# shows the cost per particle-step and where it goes (build_grid against the force pass).
# Usage: bash examples/bench/interaction_scaling.sh [cpu|gpu|both] [N ...]
set -euo pipefail
backend="${1:-both}"
shift || true
sizes=("$@")
[ ${#sizes[@]} -eq 0 ] && sizes=(1000 10000 100000 1000000)
dir="$(mktemp -d)"
motes="${MOTES:-target/release/motes}"
for n in "${sizes[@]}"; do
  # Side for a number density of 1.8e5 per m^3.
  side=$(python3 -c "print(round(($n / 1.8e5) ** (1 / 3), 6))")
  steps=$(python3 -c "print(max(5, min(200, int(2e6 / $n))))")
  cat > "$dir/cloud_$n.toml" <<TOML
[simulation]
dt = 0.0001
steps = $steps
integrator = "symplectic_euler"

[[particles]]
box = { min = [0.0, 0.0, 0.0], max = [$side, $side, $side], count = $n }
mass = 0.004
velocity_spread = [0.1, 0.1, 0.1]

[interaction]
kind = "soft_sphere"
range = 0.02
stiffness = 4000.0
damping = 1.0
TOML
  echo "== N = $n (side $side m, $steps steps)"
  "$motes" bench "$dir/cloud_$n.toml" --backend "$backend" --warmup 3 --profile
done
