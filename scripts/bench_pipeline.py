#!/usr/bin/env python3
"""pipeline_efficiency_16 with its parts measured inside the run.

    python3 scripts/bench_pipeline.py --bin target/release --config configs/cpu.toml --out FILE.json

Starts `learner launch` with the profile's actors and, after a warm-up, alternates CYCLES times:
the whole run trains for WINDOW seconds (updates/s read from two status.json rows, each a
consistent (update, wall_s) pair taken while the run is going), then every process of the run is
paused with SIGSTOP while one learner update (`bench_models --no-pytorch`) and one actor step
(`actor bench`) are timed alone on the idle machine, then SIGCONT. Each window's ideal is
cores / (update s + steps per update x step s) from the parts timed just before and just after
it; its efficiency is its updates/s over that ideal.

Why: this host's speed drifts by 20-40% from one minute to the next (notes/performance.md), so parts timed minutes before or after a run say little about the run. Interleaved at
about 25 s, the window and its parts see the same host. The pause costs the run nothing it would
notice: every credit timeout is 30 s and the pause is under 10 s, and the run's own caches are
cold after it as they are after any context switch. Standard library only; writes one JSON object.
"""
import argparse, json, os, shutil, signal, statistics, subprocess, sys, tempfile, time, tomllib


CLK_TCK = os.sysconf("SC_CLK_TCK")


def status(run_dir):
    """The (update, wall_s, env_steps) of the newest row the learner wrote to status.json, or None."""
    try:
        s = json.load(open(os.path.join(run_dir, "status.json")))
        return s["update"], s["wall_s"], s["env_steps"]
    except (OSError, ValueError, KeyError):
        return None


def cpu_seconds(pids):
    """CPU seconds (user + system, every thread) of the learner and of all actors among `pids`."""
    learner = actors = 0.0
    for pid in pids:
        try:
            cmd = open(f"/proc/{pid}/cmdline", "rb").read().split(b"\0")
            stat = open(f"/proc/{pid}/stat").read()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2:].split()
        seconds = (int(fields[11]) + int(fields[12])) / CLK_TCK
        role = os.path.basename(cmd[0].decode()), cmd[1].decode() if len(cmd) > 1 else ""
        if role == ("learner", "run"):
            learner += seconds
        elif role == ("actor", "run"):
            actors += seconds
    return learner, actors


def busy_seconds():
    """Seconds the machine's cores were busy since boot (/proc/stat: all but idle and iowait)."""
    values = [int(v) for v in open("/proc/stat").readline().split()[1:]]
    return (sum(values[:8]) - values[3] - values[4]) / CLK_TCK


def run_pids(run_dir, launcher_pid):
    """Processes whose command line names the run directory (actors, learner, page), not the launcher."""
    pids = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or int(pid) in (launcher_pid, os.getpid()):
            continue
        try:
            cmd = open(f"/proc/{pid}/cmdline", "rb").read().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if run_dir in cmd and "launch" not in cmd:
            pids.append(int(pid))
    return pids


def signal_all(pids, sig):
    for pid in pids:
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            pass


def parts(args, scratch):
    """(learner update ms, actor step ms) timed alone, each by the benches bench.sh runs."""
    actor_json, models_json = os.path.join(scratch, "actor.json"), os.path.join(scratch, "models.json")
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    # The run's own settings (`--set`), so an A/B times the parts it changes (the renderer).
    subprocess.run([f"{args.bin}/actor", "bench", "--config", args.config, "--steps", "50",
                    "--actor-steps", str(args.actor_steps), "--json", actor_json]
                   + [x for kv in args.set for x in ("--set", kv)], **quiet)
    subprocess.run([f"{args.bin}/examples/bench_models", "--config", args.config, "--no-pytorch",
                    "--updates", str(args.updates), "--json", models_json]
                   + [x for kv in args.set for x in ("--set", kv)], **quiet)
    profile = tomllib.load(open(args.config, "rb"))["profile"]
    step_ms = 1e3 / json.load(open(actor_json))[f"actor_steps_per_s_{profile}"]
    update_ms = json.load(open(models_json))[f"learner_update_ms_{profile}"]
    return update_ms, step_ms


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default="target/release")
    ap.add_argument("--config", default="configs/cpu.toml")
    ap.add_argument("--out", required=True)
    ap.add_argument("--cycles", type=int, default=5)
    ap.add_argument("--window", type=float, default=15.0, help="seconds of training per cycle")
    ap.add_argument("--warm-up", type=float, default=30.0, help="seconds after the first update before the first window")
    ap.add_argument("--actor-steps", type=int, default=300)
    ap.add_argument("--updates", type=int, default=5)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="passed on to `learner launch`, `actor bench` and `bench_models` (an A/B of one setting)")
    args = ap.parse_args()
    cores = os.cpu_count()
    scratch = tempfile.mkdtemp(prefix="bench-pipeline-")
    run_dir = os.path.join(scratch, "run")
    launcher = subprocess.Popen(
        [f"{args.bin}/learner", "launch", "--config", args.config, "--run-dir", run_dir,
         "--set", f'transport.service_prefix="bench-pipeline-{os.getpid()}"',
         "--set", "training.checkpoint_every=1000000", "--set", "evaluation.validate_every=1000000"]
        + [x for kv in args.set for x in ("--set", kv)],
        stdout=open(os.path.join(scratch, "launch.log"), "w"), stderr=subprocess.STDOUT)
    paused = []
    try:
        started = time.time()
        while (s := status(run_dir)) is None or s[0] < 1:
            if launcher.poll() is not None or time.time() - started > 300:
                sys.exit(f"bench_pipeline: the run did not start; see {scratch}/launch.log")
            time.sleep(1)
        # Steps per update from the config the learner resolved (the profile with every `--set`).
        training = tomllib.load(open(os.path.join(run_dir, "config.toml"), "rb"))["training"]
        steps_per_update = training["actors"] * training["gather_per_batch"]
        time.sleep(args.warm_up)
        paused = run_pids(run_dir, launcher.pid)
        signal_all(paused, signal.SIGSTOP)
        before = parts(args, scratch)
        cycles = []
        for i in range(args.cycles):
            signal_all(paused, signal.SIGCONT)
            time.sleep(2.0)  # status.json is rewritten every 0.5 s: its row is now from this window
            pids = run_pids(run_dir, launcher.pid)
            (u0, w0, e0), cpu0, busy0, t0 = status(run_dir), cpu_seconds(pids), busy_seconds(), time.monotonic()
            time.sleep(args.window)
            (u1, w1, e1), cpu1, busy1, t1 = status(run_dir), cpu_seconds(pids), busy_seconds(), time.monotonic()
            paused = run_pids(run_dir, launcher.pid)
            signal_all(paused, signal.SIGSTOP)
            after = parts(args, scratch)
            update_ms, step_ms = [(b + a) / 2 for b, a in zip(before, after)]
            ideal = cores / (update_ms / 1e3 + steps_per_update * step_ms / 1e3)
            rate = (u1 - u0) / (w1 - w0)
            # Where the difference goes: each role's CPU in the window against its part alone.
            # (CPU is sampled at slightly different instants from status.json; over 15 s the
            # difference is a few percent of one update.)
            learner_ms = 1e3 * (cpu1[0] - cpu0[0]) / max(u1 - u0, 1)
            actor_ms = 1e3 * (cpu1[1] - cpu0[1]) / max(e1 - e0, 1)
            cycles.append({"updates_per_s": rate, "ideal_updates_per_s": ideal, "efficiency": rate / ideal,
                           "update_ms": update_ms, "step_ms": step_ms,
                           "learner_ms_in_run": learner_ms, "step_ms_in_run": actor_ms,
                           "busy_cores": (busy1 - busy0) / (t1 - t0)})
            print(f"cycle {i + 1}: {rate:.2f} updates/s, ideal {ideal:.2f} (update {update_ms:.1f} ms, "
                  f"step {step_ms:.2f} ms): {rate / ideal:.3f}; in the run: update {learner_ms:.1f} ms "
                  f"({learner_ms / update_ms:.2f}x), step {actor_ms:.2f} ms ({actor_ms / step_ms:.2f}x), "
                  f"{cycles[-1]['busy_cores']:.2f} cores busy", flush=True)
            before = after
    finally:
        signal_all(paused, signal.SIGCONT)
        launcher.send_signal(signal.SIGINT)
        launcher.wait(timeout=120)
    effs = [c["efficiency"] for c in cycles]
    out = {
        "pipeline_efficiency_16_interleaved": statistics.median(effs),
        "pipeline_efficiency_16_interleaved_min": min(effs),
        "pipeline_efficiency_16_interleaved_max": max(effs),
        "pipeline_interleaved_cycles": len(cycles),
        "pipeline_interleaved_window_s": args.window,
        "pipeline_interleaved_updates_per_s": statistics.median(c["updates_per_s"] for c in cycles),
        "pipeline_interleaved_ideal_updates_per_s": statistics.median(c["ideal_updates_per_s"] for c in cycles),
        "pipeline_interleaved_update_ms": statistics.median(c["update_ms"] for c in cycles),
        "pipeline_interleaved_step_ms": statistics.median(c["step_ms"] for c in cycles),
        "pipeline_interleaved_update_in_run_ratio": statistics.median(c["learner_ms_in_run"] / c["update_ms"] for c in cycles),
        "pipeline_interleaved_step_in_run_ratio": statistics.median(c["step_ms_in_run"] / c["step_ms"] for c in cycles),
        "pipeline_interleaved_busy_cores": statistics.median(c["busy_cores"] for c in cycles),
    }
    json.dump(out, open(args.out, "w"), indent=1)
    print(f"pipeline_efficiency_16 interleaved: median {out['pipeline_efficiency_16_interleaved']:.3f} "
          f"(min {min(effs):.3f}, max {max(effs):.3f}) over {len(cycles)} cycles")
    shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
