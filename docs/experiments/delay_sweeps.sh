#!/usr/bin/env bash
# The delay and dropout studies of docs/sweeps.md ("What the sweeps show"), with the exact
# commands. Usage: docs/experiments/delay_sweeps.sh OUT_DIR  (about 10 minutes on 2 cores).
set -euo pipefail
out="${1:?usage: $0 OUT_DIR}"
mkdir -p "$out"

# 1. The paper's scenario: delay x loss x 3 seeds (60 runs of 60 s).
uavform sweep --grid comms.default.delay=0,0.05,0.1,0.2,0.4 --grid comms.default.loss=0,0.1,0.3,0.5 \
    --seeds 3 --quiet --out "$out/delay_loss"

# 2. Delay compensation off and on, without and with loss (40 runs).
uavform sweep --grid controller.compensation=none,predict --grid comms.default.delay=0,0.05,0.1,0.2,0.4 \
    --grid comms.default.loss=0,0.3 --seeds 2 --quiet --out "$out/compensation"

# 3. An inner loop slowed on purpose (tilt-reference filter at 20 rad/s instead of 100, and a
#    5 ms step so that a delay is not rounded up to 10 ms): the predicted margin, then a fine
#    delay sweep of the nonlinear co-simulation around it (12 runs of 30 s).
uavform margin --set plant.tilt_ref_bandwidth=20 --set run.step=0.005 --json > "$out/slowed_margin.json"
#    The pre-flight check would refuse the delays above the model's margin: off, to fly them.
uavform sweep --set plant.tilt_ref_bandwidth=20 --set run.step=0.005 --set run.duration=30 \
    --set 'run.preflight="off"' --grid comms.default.delay=0.025,0.03,0.035,0.04,0.045,0.05 --seeds 2 --quiet --out "$out/slowed"

# 4. The paper's future work: loss and outages on the virtual-leader links alone (to UAVs 1, 2).
leaders='comms.senders=[{sender_leader = 1}, {sender_leader = 2}]'
uavform sweep --set "$leaders" --zip 'comms.senders[0].loss=0,0.1,0.3,0.5,0.7,0.9' \
    --zip 'comms.senders[1].loss=0,0.1,0.3,0.5,0.7,0.9' --seeds 2 --quiet --out "$out/leader_loss"
uavform sweep --set "$leaders" \
    --zip 'comms.senders[0].outages=[],[{start = 10.0, end = 12.0}],[{start = 10.0, end = 15.0}],[{start = 10.0, end = 20.0}]' \
    --zip 'comms.senders[1].outages=[],[{start = 10.0, end = 12.0}],[{start = 10.0, end = 15.0}],[{start = 10.0, end = 20.0}]' \
    --grid comms.stale_policy=hold,drop --seeds 2 --quiet --out "$out/leader_outage"

for d in delay_loss compensation slowed leader_loss leader_outage; do
    uavform analyze "$out/$d"/* --no-plots > "$out/$d.txt" || true
done
