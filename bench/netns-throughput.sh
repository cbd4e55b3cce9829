#!/usr/bin/env bash
# Rounds per second of agents in lockstep, side by side in one run: `launch` on loopback
# (plain TCP), a plan on loopback (mutual TLS and a collector, one host), and a plan across
# network namespaces (one host per player and one for the collector, on a bridge, addresses
# 10.77.0.k of a subnet that exists only inside them), over TLS and over QUIC. Needs root and iproute2; removes its
# namespaces on exit. Run from the repository's root after
# `cargo build --release -p nashflow-agent-bin` (or NASHFLOW_AGENT=target/release-agents/nashflow-agent).
# `bench/netns-throughput.sh ring50` runs one case. Figures: docs/agents.md.
set -euo pipefail
bin=${NASHFLOW_AGENT:-target/release/nashflow-agent}
work=$(mktemp -d)
tag="nfb-$$"
made=()
cleanup() {
  for ns in "${made[@]}"; do ip netns del "$ns" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT

# hosts N: namespaces $tag-h1 … $tag-hN on the bridge of $tag-sw, host k at 10.77.0.k
hosts() {
  ip netns add "$tag-sw"; made+=("$tag-sw")
  ip -n "$tag-sw" link add br0 type bridge
  ip -n "$tag-sw" link set br0 up
  for k in $(seq 1 "$1"); do
    ip netns add "$tag-h$k"; made+=("$tag-h$k")
    ip link add eth0 netns "$tag-h$k" type veth peer name "p$k" netns "$tag-sw"
    ip -n "$tag-sw" link set "p$k" master br0
    ip -n "$tag-sw" link set "p$k" up
    ip -n "$tag-h$k" addr add "10.77.0.$k/24" dev eth0
    ip -n "$tag-h$k" link set eth0 up
    ip -n "$tag-h$k" link set lo up
  done
}

# mean rounds/s per agent and the slowest agent's wall time, from a summary.json
report() {
  python3 - "$1" "$2" <<'EOF'
import json, sys
agents = json.load(open(sys.argv[2]))["agents"]
rate = sum(a["rounds_per_second"] for a in agents) / len(agents)
wall = max(a["wall_seconds"] for a in agents)
print(f"{sys.argv[1]:<28} {rate:>9.0f} rounds/s per agent   slowest agent {wall:6.2f} s")
EOF
}

# case NAME PLAYERS PORT-BASE SCENARIO SETS… (each case its own ports: the last one's may
# still be in TIME_WAIT)
case_() {
  local name=$1 players=$2 port=$3 scenario=$4; shift 4
  local sets=()
  for s in "$@"; do sets+=(--set "$s"); done
  echo "== $name ($players agents)"
  "$bin" launch "$scenario" "${sets[@]}" --no-plots --out "$work/$name-launch" >/dev/null
  report "launch, loopback, plain TCP" "$work/$name-launch/summary.json"
  for way in loopback:tls netns:tls netns:quic; do
    local where=${way%:*} transport=${way#*:}
    local dir="$work/$name-$where-$transport"
    mkdir -p "$dir"
    if [ "$where" = loopback ]; then
      echo 127.0.0.1 >"$dir/hosts"; collector="127.0.0.1:$port"; base=$port
    else
      seq 1 "$players" | sed 's/^/10.77.0./' >"$dir/hosts"
      collector="10.77.0.$((players + 1))"; base=$port
    fi
    "$bin" plan "$scenario" "${sets[@]}" --hosts "$dir/hosts" --collector "$collector" \
      --port-base "$base" --transport "$transport" --out "$dir/plan.toml" >/dev/null
    "$bin" certs "$dir/plan.toml" --out "$dir/certs" >/dev/null
    local pids=()
    for k in $(seq 1 "$players"); do
      local run=()
      [ "$where" = netns ] && run=(ip netns exec "$tag-h$k")
      "${run[@]}" "$bin" agent "$scenario" "${sets[@]}" --plan "$dir/plan.toml" \
        --certs "$dir/certs" --player "$k" --trace "$dir/trace-$k.cbor" 2>>"$dir/agents.log" &
      pids+=($!)
    done
    local run=()
    [ "$where" = netns ] && run=(ip netns exec "$tag-h$((players + 1))")
    "${run[@]}" "$bin" collect "$scenario" "${sets[@]}" --plan "$dir/plan.toml" \
      --certs "$dir/certs" --out "$dir/out" --no-plots >/dev/null 2>"$dir/collect.log" \
      || { echo "plan, $where, $transport: failed: $(grep -m1 -o 'player [0-9]*: no message.*' "$dir/agents.log")"; wait; continue; }
    wait "${pids[@]}"
    report "plan, $where, $transport" "$dir/out/summary.json"
  done
}

hosts 51
exact=(controller.period=0.01 'controller.method="exact"' network.period=0.01)
cases=${1:-example2,ring50}
[[ $cases == *example2* ]] && case_ example2 6 17000 scenarios/paper-example2-state.toml \
  "${exact[@]}" simulation.t_end=100
[[ $cases == *ring50* ]] && case_ ring50 50 18000 scenarios/ring-10-state.toml "${exact[@]}" \
  graph.nodes=50 game.players=50 simulation.t_end=20
true
