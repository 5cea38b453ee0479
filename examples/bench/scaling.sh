#!/usr/bin/env bash
# W1 rain (gravity, drag, a rough ground plane, symplectic Euler) at N = 1e3 ... 1e7 particles,
# timed by `motes bench` on both engines: where the GPU's fixed per-dispatch cost stops
# dominating. Usage: bash examples/bench/scaling.sh [OUT.csv]   (needs `cargo build --release`)
set -uo pipefail
cd "$(dirname "$0")/../.."
motes=target/release/motes
out="${1:-/dev/stdout}"
tmp="$(mktemp -d)"
echo "n,backend,ms_per_step,particle_steps_per_s" > "$out"
for n in 1000 10000 100000 1000000 10000000; do
  steps=$(( n >= 1000000 ? 20 : (n >= 100000 ? 200 : 2000) ))
  cat > "$tmp/w1.toml" <<TOML
[simulation]
dt = 0.001
steps = $steps
integrator = "symplectic_euler"
seed = 12345

[[particles]]
box = { min = [-10.0, 0.0, -10.0], max = [10.0, 20.0, 10.0], count = $n }
mass = 1.0

[gravity]
g = [0.0, -9.81, 0.0]

[drag]
kd = 0.1

[[planes]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
restitution = 0.5
friction = 0.3
TOML
  for b in cpu gpu; do
    line=$("$motes" bench "$tmp/w1.toml" --warmup 3 --backend "$b" 2>&1 | grep -E "particle-steps/s|error" | tail -1)
    rate=$(echo "$line" | grep -oE '[0-9.]+e[+-]?[0-9]+ particle-steps/s' | cut -d' ' -f1)
    ms=$(echo "$line" | grep -oE '[0-9.]+ ms/step' | cut -d' ' -f1)
    if [ -n "$rate" ]; then
      echo "$n,$b,$ms,$rate" >> "$out"
    else
      echo "$n,$b,,$(echo "$line" | tr ',' ';')" >> "$out"
    fi
  done
done
rm -rf "$tmp"
