#!/usr/bin/env bash
# RQ2: positive-only IRR y-hat with the gripper-width gate, 3 seeds, the rq2m recipe (50 epochs, 320 k env steps)
cd "$(dirname "$0")/../.."
. .venv/bin/activate
export PYTHONPATH=$PWD/../rq2g_wt  # a frozen copy of the code: edits in the checkout do not reach the queued runs
COMMON="--envs 64 --batch 256 --hidden 128,128 --utd 8 --warmup 2000 --init-alpha 0.01 --eval-every 5 --no-replay-ckpt --epochs 50 --final-seeds 0,1"
for s in 0 1 2; do
  d=runs/rq2g/irr-gated_s$s
  [ -f $d/summary.json ] && continue
  t0=$(date +%s)
  irr-jax train --reward irr-decision --bank runs/banks/pi0_g4_po_grip --phi assets/policies/visual_pi0 $COMMON --seed $s --out $d > $d.stdout 2> $d.stderr
  echo "irr-gated s$s rc=$? $(( $(date +%s) - t0 )) s $(date -u +%H:%M)" >> runs/rq2g/queue.log
done
