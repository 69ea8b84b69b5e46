#!/usr/bin/env bash
# RQ2: positive-only IRR, eq. 5's graded score as r_T (the seed's condition 3), 3 seeds, the rq2m recipe
cd "$(dirname "$0")/../.."
. .venv/bin/activate
export PYTHONPATH=$PWD/../rq2e_wt  # a frozen copy of the code: edits in the checkout do not reach the queued runs
COMMON="--envs 64 --batch 256 --hidden 128,128 --utd 8 --warmup 2000 --init-alpha 0.01 --eval-every 5 --no-replay-ckpt --epochs 50 --final-seeds 0,1"
for s in 0 1 2; do
  d=runs/rq2e/irr-graded_s$s
  [ -f $d/summary.json ] && continue
  t0=$(date +%s)
  irr-jax train --reward irr --bank runs/banks/pi0_g4_po --phi assets/policies/visual_pi0 $COMMON --seed $s --out $d > $d.stdout 2> $d.stderr
  echo "irr-graded s$s rc=$? $(( $(date +%s) - t0 )) s $(date -u +%H:%M)" >> runs/rq2e/queue.log
done
