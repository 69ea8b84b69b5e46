#!/usr/bin/env bash
# RQ2 matched comparison: oracle vs positive-only IRR y-hat, 3 seeds, 50 epochs (320 k env steps) each
cd "$(dirname "$0")/../.."
. .venv/bin/activate
export PYTHONPATH=../rq2m_wt  # a frozen worktree of commit 24f3608: edits in the checkout did not reach the queued runs
COMMON="--envs 64 --batch 256 --hidden 128,128 --utd 8 --warmup 2000 --init-alpha 0.01 --eval-every 5 --no-replay-ckpt --epochs 50 --final-seeds 0,1"
for s in 0 1 2; do
  for r in oracle irr-decision; do
    d=runs/rq2m/${r}_s$s
    [ -f $d/summary.json ] && continue
    extra=""; [ $r = irr-decision ] && extra="--bank runs/banks/pi0_g4_po --phi assets/policies/visual_pi0"
    t0=$(date +%s)
    irr-jax train --reward $r $extra $COMMON --seed $s --out $d > $d.stdout 2> $d.stderr
    echo "$r s$s rc=$? $(( $(date +%s) - t0 )) s $(date -u +%H:%M)" >> runs/rq2m/queue.log
  done
done
