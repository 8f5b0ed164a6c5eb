"""Merge the pieces scripts/bench.sh wrote under bench/raw and bench/runs into bench/report.json
(one flat object of numbers) and bench/report.md (a table of the figures against their targets).
Standard library only: it runs on a fresh machine before anything else is installed."""
import argparse, csv, glob, json, os, platform, re, subprocess, time

TARGETS = [
    # key, label, comparison, bound, unit
    ("env_steps_per_s_cpu", "physics + render + readback, 64x64, one core", ">=", 1000, "steps/s"),
    ("actor_steps_per_s_cpu", "full actor step, cpu (K=1000, the profile's T), one core", ">=", 150, "steps/s"),
    ("actor_overhead_share_cpu", "non-network overhead of the actor step", "<", 0.20, "share"),
    ("ipc_vs_memcpy_slice_paper", "iceoryx2 slice delivery / one memcpy (paper slice)", "<=", 1.5, "x"),
    ("ipc_speedup_slice_paper", "iceoryx2 vs socket + bincode (paper slice)", ">=", 5.0, "x faster"),
    ("learner_ratio_vs_pytorch_cpu", "learner update, ours / PyTorch (cpu)", "<=", 1.0, "ratio"),
    ("learner_ratio_vs_pytorch_paper", "learner update, ours / PyTorch (paper)", "<=", 1.0, "ratio"),
    ("learner_idle_share_16", "learner idle for want of data, 16 actors", "<=", 0.10, "share"),
    ("policy_lag_p99_16", "policy lag p99, 16 actors", "<=", 2, "versions"),
    ("pipeline_efficiency_16", "updates/s, 16 actors / what the cores could do with the parts timed inside the run", ">=", 0.9, "ratio"),
    ("gym_env_over_rust", "one PlayroomEnv / the Rust playroom's own rate (actor bench, env_steps_per_s_cpu)", ">=", 0.9, "ratio"),
    ("gym_env_over_native_gl", "one PlayroomEnv / the Rust playroom in a native loop with GL, same frames, cpu", ">=", 0.9, "ratio"),
    ("gym_vector_2_over_env", "PlayroomVectorEnv, 2 rooms / one PlayroomEnv, two cores", ">=", 1.8, "x"),
    ("gym_vector_4_over_env", "PlayroomVectorEnv, 4 rooms / one PlayroomEnv, two cores", ">=", 1.8, "x"),
]


REQUIRED = [
    "env_steps_per_s_cpu", "actor_steps_per_s_cpu", "actor_overhead_share_cpu", "ipc_speedup_slice_paper",
    "ipc_vs_memcpy_slice_paper", "ipc_p50_us_slice_paper", "learner_ratio_vs_pytorch_cpu",
    "learner_ratio_vs_pytorch_paper", "learner_idle_share_16", "policy_lag_p99_16", "scaling_efficiency_16",
    "actor_rss_mb", "learner_rss_mb",
]


def load_json(path):
    with open(path) as f:
        return json.load(f)


def run_figures(path, warm_up):
    """Rates over the rows after `warm_up` seconds of one `learner launch` run's metrics.csv."""
    with open(path) as f:
        rows = [r for r in csv.DictReader(f)]
    rows = [r for r in rows if float(r["wall_s"]) >= warm_up] or rows
    if len(rows) < 2:
        return None
    first, last = rows[0], rows[-1]
    dt = float(last["wall_s"]) - float(first["wall_s"])
    lags = sorted(float(r["policy_lag_max"]) for r in rows)
    return {
        "env_steps_per_s": (float(last["env_steps"]) - float(first["env_steps"])) / dt,
        "updates_per_s": (float(last["update"]) - float(first["update"])) / dt,
        "idle_share": sum(float(r["idle_share"]) for r in rows) / len(rows),
        "policy_lag_p99": lags[min(len(lags) - 1, int(0.99 * len(lags)))],
        "seconds": dt,
    }


def run_id(bench_dir, part):
    """The bench.sh invocation that wrote a section (bench/raw/<part>.run), or None."""
    try:
        with open(os.path.join(bench_dir, "raw", f"{part}.run")) as f:
            return f.read().strip() or None
    except OSError:
        return None


def machine():
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(l.split(":", 1)[1].strip() for l in f if l.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{os.cpu_count()} cores, {cpu}, {platform.platform()}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dir", default="bench")
    ap.add_argument("--warm-up", type=float, default=25.0)
    args = ap.parse_args()
    out = {}
    for path in sorted(glob.glob(os.path.join(args.dir, "raw", "*.json"))):
        # memory.json is read below; pipeline_*.json are the pipeline's own parts, kept apart so their
        # keys do not overwrite the actor and models sections' figures.
        # gym*.json are the Python environments' (read below with a gym_ prefix), whose keys would
        # otherwise overwrite the actor section's.
        if os.path.basename(path) == "memory.json" or os.path.basename(path).startswith(("pipeline_", "gym", "scaling_figures")):
            continue
        out.update({k: v for k, v in load_json(path).items() if isinstance(v, (int, float))})

    cores = os.cpu_count() or 1
    scaling = {}
    for path in glob.glob(os.path.join(args.dir, "runs", "actors-*", "metrics.csv")):
        n = int(re.search(r"actors-(\d+)", path).group(1))
        fig = run_figures(path, args.warm_up)
        if fig:
            scaling[n] = fig
    # The runs' directories are not kept (bench/runs is ignored by git); their figures are, in
    # raw/scaling_figures.json, so a report of some sections only (`--only`) keeps the others'.
    figures_path = os.path.join(args.dir, "raw", "scaling_figures.json")
    kept = {int(n): fig for n, fig in load_json(figures_path).items()} if os.path.exists(figures_path) else {}
    if scaling:
        scaling = {**kept, **scaling}  # this run's sizes replace those it measured again
        with open(figures_path, "w") as f:
            json.dump({str(n): fig for n, fig in sorted(scaling.items())}, f, indent=1)
    else:
        scaling = kept
    for n, fig in sorted(scaling.items()):
        out[f"scaling_env_steps_per_s_{n}"] = fig["env_steps_per_s"]
        out[f"scaling_updates_per_s_{n}"] = fig["updates_per_s"]
        out[f"learner_idle_share_{n}"] = fig["idle_share"]
        out[f"policy_lag_p99_{n}"] = fig["policy_lag_p99"]
    # Ideal: one actor's own single-core step rate (the step benchmark) times the cores the actors
    # can use. One actor in a run is throttled by the learner's credits, not by its core, so the
    # 1-actor run is no baseline; the learner shares the cores, so efficiency < 1 is expected.
    # Only when the actor and scaling sections come from one bench.sh invocation (bench/raw/*.run).
    base = out.get("actor_steps_per_s_cpu")
    if base and run_id(args.dir, "actor_cpu") is not None and run_id(args.dir, "actor_cpu") == run_id(args.dir, "scaling"):
        for n, fig in scaling.items():
            out[f"scaling_efficiency_{n}"] = fig["env_steps_per_s"] / (base * min(n, cores))
    # Pipeline efficiency: updates/s of `learner launch` with 16 actors on the cpu profile against
    # what the cores could do with the parts: each update costs one learner update plus actors x
    # gather_per_batch actor steps (at the profile's own T), so the ideal is
    # cores / (update s + steps per update x step s). The parts are the mean of those measured just
    # before and just after the 16-actor run (bench.sh's pipeline_parts), since this host's speed
    # drifts between minutes; the ideal from the actor and models sections, measured earlier in the
    # same invocation, is shown beside it. Only from files of one bench.sh invocation.
    import tomllib
    with open("configs/cpu.toml", "rb") as f:
        gather = tomllib.load(f).get("training", {}).get("gather_per_batch", 3)
    steps = 16 * gather
    ideal_of = lambda update_ms, step_ms: cores / (update_ms / 1e3 + steps * step_ms / 1e3)
    rate16 = out.get("scaling_updates_per_s_16")
    bracket = {}
    for when in ["before", "after"]:
        try:
            a = load_json(os.path.join(args.dir, "raw", f"pipeline_actor_{when}.json"))
            m = load_json(os.path.join(args.dir, "raw", f"pipeline_models_{when}.json"))
            bracket[when] = (m["learner_update_ms_cpu"], 1e3 / a["actor_steps_per_s_cpu"])
        except (OSError, KeyError):
            pass
    if rate16 and len(bracket) == 2 and run_id(args.dir, "scaling") is not None:
        update_ms = sum(b[0] for b in bracket.values()) / 2
        step_ms = sum(b[1] for b in bracket.values()) / 2
        out["pipeline_steps_per_update_16"] = steps
        out["pipeline_update_ms_16"] = update_ms
        out["pipeline_step_ms_16"] = step_ms
        for when, (u, st) in bracket.items():
            out[f"pipeline_update_ms_{when}_16"] = u
            out[f"pipeline_step_ms_{when}_16"] = st
        out["pipeline_ideal_updates_per_s_16"] = ideal_of(update_ms, step_ms)
        out["pipeline_efficiency_16_bracketed"] = rate16 / out["pipeline_ideal_updates_per_s_16"]
    # The figure of record: scripts/bench_pipeline.py times the parts inside one 16-actor run,
    # paused between 15-s windows, so each window and its parts see the host at the same speed;
    # the median over the windows. The bracketed and early-section figures stay beside it.
    interleaved_path = os.path.join(args.dir, "raw", "pipeline_interleaved.json")
    if os.path.exists(interleaved_path) and run_id(args.dir, "pipeline") is not None:
        out.update(load_json(interleaved_path))
        out["pipeline_efficiency_16"] = out["pipeline_efficiency_16_interleaved"]
    # The renderer A/B (bench.sh's renderer section): runs alternated vulkan, gl, gl, vulkan, so a
    # steady drift of the host's speed cancels in the ratio of the means.
    renderer = {}
    if run_id(args.dir, "renderer") is not None:
        for path in sorted(glob.glob(os.path.join(args.dir, "raw", "renderer_*_*.json"))):
            backend = os.path.basename(path)[:-len(".json")].split("_")[-1]
            renderer.setdefault(backend, []).append(load_json(path))
    if {"vulkan", "gl"} <= renderer.keys():
        mean = lambda runs, k: sum(r[k] for r in runs) / len(runs)
        for backend, runs in renderer.items():
            out[f"renderer_{backend}_updates_per_s_16"] = mean(runs, "pipeline_interleaved_updates_per_s")
            out[f"renderer_{backend}_efficiency_16"] = mean(runs, "pipeline_efficiency_16_interleaved")
            out[f"renderer_{backend}_step_in_run_ratio_16"] = mean(runs, "pipeline_interleaved_step_in_run_ratio")
            out[f"renderer_{backend}_step_ms_16"] = mean(runs, "pipeline_interleaved_step_ms")
        out["renderer_gl_vs_vulkan_updates_per_s_16"] = out["renderer_gl_updates_per_s_16"] / out["renderer_vulkan_updates_per_s_16"]
    runs = {part: run_id(args.dir, part) for part in ["actor_cpu", "models", "scaling"]}
    one_run = None not in runs.values() and len(set(runs.values())) == 1
    update_early, rate_early = out.get("learner_update_ms_cpu"), out.get("actor_steps_per_s_cpu")
    if rate16 and update_early and rate_early and one_run:
        out["pipeline_efficiency_16_section_parts"] = rate16 / ideal_of(update_early, 1e3 / rate_early)
    mem_path = os.path.join(args.dir, "raw", "memory.json")
    if os.path.exists(mem_path):
        m = load_json(mem_path)
        if m["actors_seen"]:
            out["actor_rss_mb"] = m["actor_rss_kb_total"] / m["actors_seen"] / 1024
            out["actor_pss_mb"] = m["actor_pss_kb_total"] / m["actors_seen"] / 1024
        if m["learners_seen"]:
            out["learner_rss_mb"] = m["learner_rss_kb"] / 1024
            out["learner_pss_mb"] = m["learner_pss_kb"] / 1024
        out["shm_mb_16"] = m["dev_shm_kb"] / 1024
    gym_path = os.path.join(args.dir, "raw", "gym.json")
    if os.path.exists(gym_path):
        out.update({f"gym_{k}": v for k, v in load_json(gym_path).items()})
    # The keys users rely on are always present (null where a part was skipped or failed).
    for key in REQUIRED + ["pipeline_efficiency_16"]:
        out.setdefault(key, None)
    with open(os.path.join(args.dir, "report.json"), "w") as f:
        json.dump(out, f, indent=1, sort_keys=True)

    def fmt(v):
        return "—" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))

    lines = [
        "# Benchmarks",
        "",
        f"Machine: {machine()}. Written {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} by `scripts/bench.sh`.",
        "Ratios are measured in the same run as their baseline; absolute figures beside them.",
        "",
        "## Targets",
        "",
        "| target | measured | bound | met |",
        "|---|---|---|---|",
    ]
    ops = {">=": lambda a, b: a >= b, "<=": lambda a, b: a <= b, "<": lambda a, b: a < b}
    for key, label, op, bound, unit in TARGETS:
        v = out.get(key)
        met = "—" if v is None else ("yes" if ops[op](v, bound) else "**no**")
        lines.append(f"| {label} (`{key}`) | {fmt(v)} {unit} | {op} {bound} | {met} |")
    lines += ["", "## Actor step, stage by stage (ms per step, one thread)", "", "| stage | cpu | paper |", "|---|---|---|"]
    stages = sorted({k[len("actor_ms_"):-len("_cpu")] for k in out if k.startswith("actor_ms_") and k.endswith("_cpu") and "_t40" not in k and "_t5" not in k})
    for s in stages:
        lines.append(f"| {s.replace('_', ' ')} | {fmt(out.get(f'actor_ms_{s}_cpu'))} | {fmt(out.get(f'actor_ms_{s}_paper'))} |")
    for key in ["actor_steps_per_s", "actor_steps_per_s_t5", "actor_steps_per_s_t40", "actor_network_share", "actor_overhead_share", "env_steps_per_s"]:
        lines.append(f"| {key.replace('_', ' ')} | {fmt(out.get(key + '_cpu'))} | {fmt(out.get(key + '_paper'))} |")
    lines += ["", "## Transport (p50 / p99 µs, messages/s)", "", "| message | iceoryx2 | socket + bincode | memcpy | iceoryx2 speed-up vs socket | iceoryx2 / memcpy |", "|---|---|---|---|---|---|"]
    for what in ["slice_cpu", "slice_paper", "weights_cpu", "weights_paper"]:
        cells = []
        for way in ["ipc", "socket", "memcpy"]:
            p50, p99, rate = (out.get(f"{way}_{s}_{what}") for s in ["p50_us", "p99_us", "per_s"])
            cells.append(f"{fmt(p50)} / {fmt(p99)} ({fmt(rate)}/s)")
        lines.append(f"| {what.replace('_', ' ')} | " + " | ".join(cells) + f" | {fmt(out.get('ipc_speedup_' + what))} | {fmt(out.get('ipc_vs_memcpy_' + what))} |")
    for k in sorted(k for k in out if k.startswith("broadcast_")):
        lines.append(f"\nWeight broadcast to subscribed actors, loaded (`{k}`): {fmt(out[k])} ms.")
    lines += ["", "## Remote actors: a slice through two bridges and zenoh (loopback TCP) against local iceoryx2", "",
              "| profile | local p50 / p99 µs | remote p50 / p99 µs | added p50 µs | local slices/s | remote slices/s | remote / local | remote MB/s |",
              "|---|---|---|---|---|---|---|---|"]
    for p in ["cpu", "paper"]:
        g = lambda k: out.get(f"bridge_{k}_{p}")
        lines.append(f"| {p} | {fmt(g('local_p50_us_slice'))} / {fmt(g('local_p99_us_slice'))} | {fmt(g('remote_p50_us_slice'))} / {fmt(g('remote_p99_us_slice'))} | "
                     f"{fmt(g('added_latency_us_p50'))} | {fmt(g('local_slices_per_s'))} | {fmt(g('remote_slices_per_s'))} | {fmt(g('throughput_vs_local'))} | {fmt(g('remote_mb_per_s'))} |")
    lines += ["", "## Learner update at batch 32 (ms, one thread)", "", "| profile | ours | PyTorch | ratio | PyTorch, our malloc setting | ratio | PyTorch, channels-last (our layout) | ratio |", "|---|---|---|---|---|---|---|---|"]
    for p in ["cpu", "paper"]:
        lines.append(f"| {p} | {fmt(out.get('learner_update_ms_' + p))} | {fmt(out.get('pytorch_update_ms_' + p))} | {fmt(out.get('learner_ratio_vs_pytorch_' + p))} | {fmt(out.get('pytorch_update_ms_same_malloc_' + p))} | {fmt(out.get('learner_ratio_vs_pytorch_same_malloc_' + p))} | {fmt(out.get('pytorch_update_ms_channels_last_' + p))} | {fmt(out.get('learner_ratio_vs_pytorch_channels_last_' + p))} |")
    lines += ["", f"## Scaling (cpu profile, `learner launch`, {cores} cores; rates after {args.warm_up:.0f} s of warm-up)", "",
              "| actors | env steps/s | updates/s | efficiency vs ideal | learner idle | policy lag p99 |", "|---|---|---|---|---|---|"]
    for n, fig in sorted(scaling.items()):
        lines.append(f"| {n} | {fig['env_steps_per_s']:.0f} | {fig['updates_per_s']:.2f} | {fmt(out.get(f'scaling_efficiency_{n}'))} | {fig['idle_share']:.3f} | {fig['policy_lag_p99']:.0f} |")
    lines += ["", "Ideal = the full actor step's single-core rate (above) × min(actors, cores); the learner shares the cores.", ""]
    lines += ["## Pipeline (16 actors, cpu profile, its own T)", ""]
    if out.get("pipeline_efficiency_16_interleaved") is not None:
        g = lambda k: fmt(out.get(f"pipeline_interleaved_{k}"))
        lines += [f"- **parts timed inside the run** (`scripts/bench_pipeline.py`: {g('cycles')} windows of {g('window_s')} s, "
                  f"the run paused between them while one update and one actor step are timed alone): efficiency "
                  f"{fmt(out['pipeline_efficiency_16_interleaved'])} (median; {fmt(out['pipeline_efficiency_16_interleaved_min'])}–"
                  f"{fmt(out['pipeline_efficiency_16_interleaved_max'])}); {g('updates_per_s')} updates/s against an ideal of "
                  f"{g('ideal_updates_per_s')} (update {g('update_ms')} ms, actor step {g('step_ms')} ms)",
                  f"- in the run, against the parts alone: learner CPU per update {g('update_in_run_ratio')}×, actor CPU per env step "
                  f"{g('step_in_run_ratio')}× (every thread of each process); {g('busy_cores')} cores busy"]
        if out.get("actor_step_cold_vs_warm_cpu") is not None:
            lines.append(f"- an actor step alone on a last-level cache flushed every turn (`actor bench --cold`, the actor section): "
                         f"{fmt(out['actor_step_cold_vs_warm_cpu'])}× the CPU of the warm step (`actor_step_cold_vs_warm_cpu`): "
                         f"between two turns of one actor the learner's update and the other actors' turns run")
    if out.get("pipeline_efficiency_16_bracketed") is not None:
        b = {w: (fmt(out[f"pipeline_update_ms_{w}_16"]), fmt(out[f"pipeline_step_ms_{w}_16"])) for w in ["before", "after"]}
        lines += [f"- bracketed, the parts measured just before and just after the scaling section's 16-actor run (mean): learner update "
                  f"{fmt(out['pipeline_update_ms_16'])} ms ({b['before'][0]} before, {b['after'][0]} after); actor step "
                  f"{fmt(out['pipeline_step_ms_16'])} ms ({b['before'][1]}, {b['after'][1]}); "
                  f"{out['pipeline_steps_per_update_16']} env steps per update (16 actors × gather_per_batch)",
                  f"- ideal: {cores} cores / (update + steps × step) = {fmt(out['pipeline_ideal_updates_per_s_16'])} updates/s; "
                  f"measured: {fmt(out['scaling_updates_per_s_16'])} updates/s; efficiency {fmt(out['pipeline_efficiency_16_bracketed'])}"]
        if out.get("pipeline_efficiency_16_section_parts") is not None:
            lines.append(f"- with the parts of the actor and models sections above, measured earlier in this run: "
                         f"{fmt(out['pipeline_efficiency_16_section_parts'])} (the host's speed drifts between minutes)")
        lines.append("")
    else:
        lines += ["- bracketed figure not computed: it needs the scaling section of one `scripts/bench.sh` run, with the "
                  "parts it measures before and after its 16-actor run (bench/raw/pipeline_*.json).", ""]
    if out.get("renderer_gl_vs_vulkan_updates_per_s_16") is not None:
        r = lambda b, k: fmt(out.get(f"renderer_{b}_{k}_16"))
        lines += ["## Renderer: lavapipe against GL on the same rasteriser (16 actors, cpu profile)", "",
                  "Four pipeline runs, alternated vulkan, gl, gl, vulkan; each figure the mean of its backend's two runs.", "",
                  "| renderer | updates/s | efficiency | actor step alone (ms) | actor CPU per env step in the run / alone |", "|---|---|---|---|---|"]
        for b, label in [("vulkan", "lavapipe (`vulkan`)"), ("gl", "GL (`gl`, the cpu profile's)")]:
            lines.append(f"| {label} | {r(b, 'updates_per_s')} | {r(b, 'efficiency')} | {r(b, 'step_ms')} | {r(b, 'step_in_run_ratio')}× |")
        lines += ["", f"GL / lavapipe, updates/s: **{fmt(out['renderer_gl_vs_vulkan_updates_per_s_16'])}×** (`renderer_gl_vs_vulkan_updates_per_s_16`).", ""]
    if out.get("gym_env_steps_per_s") is not None:
        lines += ["## The Python environments (cpu profile, one process)", "",
                  "| what | steps/s | ratio |", "|---|---|---|",
                  f"| the Rust playroom in a native loop (`Room.native_steps_per_s`), lavapipe | {fmt(out.get('gym_native_steps_per_s'))} | 1 |",
                  f"| the same, GL (the profile's renderer) | {fmt(out.get('gym_native_gl_steps_per_s'))} | |",
                  f"| the playroom stepped from Python (`playroom._room.Room`), lavapipe | {fmt(out['gym_room_steps_per_s'])} | {fmt(out.get('gym_room_over_native'))}× the native loop |",
                  f"| `PlayroomEnv` (a worker process, GL; the default) | {fmt(out['gym_env_steps_per_s'])} | {fmt(out.get('gym_env_over_native_gl'))}× the GL native loop |",
                  f"| `PlayroomEnv(workers=\"threads\")` (this process, lavapipe) | {fmt(out.get('gym_env_threads_steps_per_s'))} | {fmt(out.get('gym_env_threads_over_native'))}× the native loop |",
                  f"| the Rust playroom (`actor bench`, same section) | {fmt(out.get('gym_rust_env_steps_per_s'))} | `PlayroomEnv` {fmt(out.get('gym_env_over_rust'))}× it |"]
        for n in (1, 2, 4, 8):
            lines.append(f"| `PlayroomVectorEnv`, {n} rooms | {fmt(out.get(f'gym_vector_{n}_steps_per_s'))} | {fmt(out.get(f'gym_vector_{n}_over_env'))}× one `PlayroomEnv` |")
        lines.append(f"| `PlayroomVectorEnv`, 2 rooms on worker threads | {fmt(out.get('gym_vector_2_threads_steps_per_s'))} | {fmt(out.get('gym_vector_2_threads_over_env'))}× one `PlayroomEnv` |")
        lines.append(f"| 2 rooms, each in a native loop of its own thread (the host's ceiling for 2 rooms on threads) | {fmt(out.get('gym_native_2_steps_per_s'))} "
                     f"| {fmt(out.get('gym_native_2_over_env'))}× one `PlayroomEnv`; the 2-room vector env {fmt(out.get('gym_vector_2_over_native_2'))}× it |")
        lines.append("")
    lines += ["## Memory (16 actors)", ""]
    for k in ["actor_rss_mb", "actor_pss_mb", "learner_rss_mb", "learner_pss_mb", "shm_mb_16"]:
        lines.append(f"- `{k}`: {fmt(out.get(k))} MB")
    lines.append("")
    with open(os.path.join(args.dir, "report.md"), "w") as f:
        f.write("\n".join(lines))


if __name__ == "__main__":
    main()
