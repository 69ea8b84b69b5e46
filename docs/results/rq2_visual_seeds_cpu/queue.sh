#!/usr/bin/env bash
# RQ2 over the visual pi_0: learner seeds 1 and 2 of the oracle and positive-only IRR y-hat (seed 0: runs/rq2v_*),
# the same flags as seed 0; each seed's pair runs side by side on the 2 cores.
set -u
. .venv/bin/activate
common="--base visual --base-checkpoint assets/policies/visual_pi0_dagger --envs 64 --batch 256 --utd 8 \
  --hidden 128,128 --warmup 2000 --init-alpha 0.01 --bound-translation 0.002 --bound-rotation 0 --init-log-std -3 \
  --epochs 20 --eval-every 10 --final-seeds 0 --no-replay-ckpt"
for s in 1 2; do
  irr-jax train $common --seed $s --reward oracle --out runs/rq2v_seeds/oracle_s$s > logs/rq2v_oracle_s$s.log 2>&1 &
  irr-jax train $common --seed $s --reward irr-decision --bank runs/banks/dagger_g4 \
    --phi assets/policies/visual_pi0_dagger --out runs/rq2v_seeds/irr-decision_s$s > logs/rq2v_dec_s$s.log 2>&1 &
  wait
done
