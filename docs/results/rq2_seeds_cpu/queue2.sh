#!/usr/bin/env bash
cd "$(dirname "$0")/../.."
. .venv/bin/activate
COMMON="--envs 64 --batch 256 --hidden 128,128 --utd 8 --warmup 2000 --init-alpha 0.01 --eval-every 5 --no-replay-ckpt --epochs 50 --final-seeds 0,1"
for r in oracle irr-decision; do
  d=runs/rq2m/${r}_s2
  extra=""; [ $r = irr-decision ] && extra="--bank runs/banks/pi0_g4_po --phi assets/policies/visual_pi0"
  t0=$(date +%s)
  irr-jax train --reward $r $extra $COMMON --seed 2 --out $d > $d.stdout 2> $d.stderr
  echo "$r s2 rc=$? $(( $(date +%s) - t0 )) s $(date -u +%H:%M)" >> runs/rq2m/queue.log
done
