"""The multi-host path on one host: N processes joined by `jax.distributed.initialize`, one device each, train the
same residual SAC run on their global mesh; it must agree with one process driving N devices. Prints JSON.

    irr-jax bench multiprocess --processes 2                     # a GPU host: process k sees GPU k only
    irr-jax bench multiprocess --processes 2 --platform cpu      # any machine: CPU devices, gloo collectives

Each process builds the run with `SACConfig(devices=0)` (every device of the global mesh), so envs and batches are
split over processes exactly as over the devices of one process; networks are replicated, and each process saves its
copy of the actor and critic after `--epochs` epochs. The reference is one process over N local devices (forced
host devices on a CPU) from the same seed. Agreement: every process's parameters within `--atol` of the reference
(reduction order may differ) and of each other, and the parameters moved from their initial values.
The task is the toy reach (`irr_jax.agents.toy_reach`) unless `--task` names an env (MJX physics).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import socket
import subprocess
import sys
import tempfile
import time

import numpy as np

_MODULE = "irr_jax.cli.bench.multiprocess"
_PARAMS = ("actor", "critic", "actor_init")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _train(args, devices: int) -> dict:
    """Train the check's run over `devices` devices (0: all of the global mesh); the replicated parameters as
    flat float64 arrays, the initial actor's, and the wall clock."""
    import jax

    from irr_jax.agents.sac import ResidualSAC, SACConfig
    from irr_jax.perf.scaling import task_env

    env, base = task_env(args.task, "mjx")
    toy = args.task == "toy-reach"
    n = devices or len(jax.devices())
    cfg = SACConfig(num_envs=args.per_device_envs * n, batch_size=args.per_device_batch * n, iterations_per_epoch=10,
                    buffer_capacity=max(256, 64 * args.per_device_envs * n), hidden=(16,), actor_warmup_updates=0,
                    n_step=2, execute=1 if toy else 2, time_feature=not toy, devices=devices, seed=args.seed)
    sac = ResidualSAC(env, base, cfg)
    init, epoch = sac.compiled()
    t0 = time.perf_counter()
    ts = init(jax.random.PRNGKey(cfg.seed))
    flat = lambda tree: [np.asarray(v, np.float64).ravel() for v in jax.tree.leaves(tree)]  # noqa: E731
    start = flat(ts.actor)
    for _ in range(args.epochs):
        ts, _ = epoch(ts)
    jax.block_until_ready(ts.actor)
    return {"actor": flat(ts.actor), "critic": flat(ts.critic), "actor_init": start, "updates": int(ts.updates),
            "wall_s": time.perf_counter() - t0, "global_devices": len(jax.devices()),
            "env_devices": len(ts.chunk.sharding.device_set)}


def _save(path: str, run: dict) -> None:
    arrays = {f"{k}_{i}": v for k in _PARAMS for i, v in enumerate(run[k])}
    meta = {k: v for k, v in run.items() if k not in _PARAMS} | {f"n_{k}": len(run[k]) for k in _PARAMS}
    np.savez(path, **arrays, meta=json.dumps(meta))


def _load(path: pathlib.Path) -> dict:
    with np.load(path) as z:
        run = json.loads(str(z["meta"]))
        for k in _PARAMS:
            run[k] = [z[f"{k}_{i}"] for i in range(run.pop(f"n_{k}"))]
    return run


def max_difference(a: list[np.ndarray], b: list[np.ndarray]) -> float:
    """Largest absolute difference between two parameter lists of the same shapes (an error otherwise)."""
    if len(a) != len(b) or any(x.shape != y.shape for x, y in zip(a, b, strict=True)):
        raise ValueError(f"parameter lists differ in structure: {[x.shape for x in a]} vs {[y.shape for y in b]}")
    return max(float(np.max(np.abs(x - y))) for x, y in zip(a, b, strict=True))


def compare(runs: list[dict], reference: dict, atol: float) -> dict:
    """The agreement report of the processes' runs against the one-process reference (see the module docstring)."""
    vs_ref = max(max(max_difference(r[k], reference[k]) for k in ("actor", "critic")) for r in runs)
    between = max((max_difference(r[k], runs[0][k]) for r in runs[1:] for k in ("actor", "critic")), default=0.0)
    moved = max_difference(reference["actor"], reference["actor_init"])
    same_updates = len({r["updates"] for r in runs} | {reference["updates"]}) == 1
    return {"max_abs_diff_vs_single_process": vs_ref, "max_abs_diff_between_processes": between,
            "actor_moved": moved, "same_update_count": same_updates,
            "agree": bool(vs_ref <= atol and between <= atol and moved > 10 * atol and same_updates)}


def _child(args) -> int:
    import jax

    if args.platform == "cpu":
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(args.coordinator, num_processes=args.processes, process_id=args.process_id)
    if jax.process_count() != args.processes:
        raise RuntimeError(f"joined {jax.process_count()} processes, expected {args.processes}")
    run = _train(args, devices=0)
    run.update(process_id=args.process_id, local_devices=len(jax.local_devices()), platform=jax.default_backend())
    _save(args.out, run)
    jax.distributed.shutdown()
    return 0


def _spawn(args, extra: list[str], env: dict) -> subprocess.Popen:
    base = [sys.executable, "-m", _MODULE, "--task", args.task, "--epochs", str(args.epochs), "--seed", str(args.seed),
            "--per-device-envs", str(args.per_device_envs), "--per-device-batch", str(args.per_device_batch),
            "--platform", args.platform, *extra]
    return subprocess.Popen(base, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait(procs: list[subprocess.Popen], timeout: float) -> list[str]:
    """Each process's output; all are killed if one fails or the time runs out (a hung collective would wait)."""
    deadline, logs = time.monotonic() + timeout, [None] * len(procs)
    try:
        for i, p in enumerate(procs):
            logs[i] = p.communicate(timeout=max(1.0, deadline - time.monotonic()))[0]
            if p.returncode != 0:
                raise RuntimeError(f"process {i} exited with {p.returncode}:\n{logs[i][-3000:]}")
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"the processes did not finish in {timeout:.0f} s (a collective waiting on a peer?)") \
            from None
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    return logs


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.bench import emit
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--processes", type=int, default=2, help="processes, one device each")
    ap.add_argument("--platform", default="gpu", choices=["gpu", "cpu"],
                    help="gpu: process k sees GPU k (CUDA_VISIBLE_DEVICES); cpu: one CPU device each, gloo")
    ap.add_argument("--task", default="toy-reach", help="toy-reach, or an env name (MJX physics)")
    ap.add_argument("--epochs", type=int, default=2, help="learner epochs each way")
    ap.add_argument("--per-device-envs", type=int, default=8, help="envs per device")
    ap.add_argument("--per-device-batch", type=int, default=16, help="update batch per device")
    ap.add_argument("--seed", type=int, default=0, help="learner seed")
    ap.add_argument("--atol", type=float, default=1e-4, help="largest parameter difference that still agrees")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds for each stage's processes")
    ap.add_argument("--out", help="write the JSON here too")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    ap.add_argument("--process-id", type=int, help=argparse.SUPPRESS)  # internal: one process of the check
    ap.add_argument("--coordinator", help=argparse.SUPPRESS)
    ap.add_argument("--reference", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--save", help=argparse.SUPPRESS)
    args = parse_args(ap, argv, "bench multiprocess")
    top = args.process_id is None and not args.reference  # the command as typed, not one of its processes
    if top and refused_output(args.out, args.overwrite, "file", "a benchmark report"):
        return 2
    if args.processes < 2 or args.epochs < 1 or args.per_device_envs < 1 or args.per_device_batch < 1:
        raise ValueError(f"--processes >= 2, --epochs, --per-device-envs and --per-device-batch >= 1 expected, got "
                         f"{args.processes}, {args.epochs}, {args.per_device_envs}, {args.per_device_batch}")
    if args.process_id is not None:
        args.out = args.save
        return _child(args)
    if args.reference:
        import jax

        _save(args.save, {**_train(args, devices=args.processes), "platform": jax.default_backend()})
        return 0
    env = dict(os.environ)
    if args.platform == "cpu":  # the caller's XLA flags (compile options) pass on; a forced CPU device count does
        # not: each process of the distributed run owns one device, the reference one process owns all of them
        env["XLA_FLAGS"] = " ".join(f for f in env.get("XLA_FLAGS", "").split()
                                    if not f.startswith("--xla_force_host_platform_device_count"))
    if args.platform == "gpu":  # NVLink multicast off unless the caller chose otherwise (shared hosts: KINDS.md)
        env.setdefault("NCCL_NVLS_ENABLE", "0")
    with tempfile.TemporaryDirectory() as tmp:
        port, procs = _free_port(), []
        for k in range(args.processes):
            e = {**env, "JAX_PLATFORMS": "cpu"} if args.platform == "cpu" else {**env, "CUDA_VISIBLE_DEVICES": str(k)}
            procs.append(_spawn(args, ["--process-id", str(k), "--processes", str(args.processes), "--coordinator",
                                       f"127.0.0.1:{port}", "--save", f"{tmp}/p{k}.npz"], e))
        t0 = time.perf_counter()
        _wait(procs, args.timeout)
        multi_wall = time.perf_counter() - t0
        forced = f"--xla_force_host_platform_device_count={args.processes}"  # one process, N CPU devices
        e = env if args.platform == "gpu" else {**env, "JAX_PLATFORMS": "cpu",
                                                "XLA_FLAGS": f"{env['XLA_FLAGS']} {forced}".strip()}
        _wait([_spawn(args, ["--reference", "--processes", str(args.processes), "--save", f"{tmp}/ref.npz"], e)],
              args.timeout)
        runs = [_load(pathlib.Path(tmp, f"p{k}.npz")) for k in range(args.processes)]
        ref = _load(pathlib.Path(tmp, "ref.npz"))
    report = {"processes": args.processes, "platform": runs[0]["platform"], "task": args.task, "epochs": args.epochs,
              "global_devices": runs[0]["global_devices"], "local_devices_per_process": runs[0]["local_devices"],
              "env_devices": runs[0]["env_devices"], "updates": ref["updates"], "atol": args.atol,
              **compare(runs, ref, args.atol), "process_wall_s": [r["wall_s"] for r in runs],
              "multi_process_stage_wall_s": multi_wall, "single_process_wall_s": ref["wall_s"],
              "collectives_env": {k: v for k, v in sorted(os.environ.items()) if k.startswith(("NCCL_", "XLA_FLAGS"))}}
    emit(report, args.out)
    return 0 if report["agree"] else 1


if __name__ == "__main__":
    sys.exit(main())
