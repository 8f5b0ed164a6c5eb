#!/usr/bin/env python3
"""Who hands a core to whom in a running system, from a `perf sched` trace.

    perf sched record -a -o sched.data -- sleep 3      # while `learner launch` runs, after warm-up
    perf script -i sched.data -F comm,tid,pid,cpu,time,event,trace > sched.txt
    python3 scripts/sched_switches.py sched.txt

Counts every context switch by (the thread that left, how it left, the thread that came in, same
process or not). A thread is `main` when it is its process's first thread and `sub` otherwise (in
an actor: lavapipe's queue thread, which runs every submit), `learner`, `idle` or `other`. How it
left is the kernel's prev_state: R preempted, S blocked. The last line counts switches between
processes, the ones that hand a core to another address space and its caches.

Why: /proc's voluntary/involuntary counts say how often an actor gives up its core, not to whom;
the pairs say whether a cut is a cheap hand-off inside one process or a switch to another actor.
Standard library only.
"""
import collections, re, sys

EVENT = re.compile(r"^\s*(\S.*?)\s+(\d+)/(\d+)\s+\[(\d+)\]\s+([\d.]+):\s+(\S+):\s+(.*)$")


def main(path):
    process_of = {}  # tid -> pid, from every event's "pid/tid" prefix
    switches = []
    for line in open(path):
        m = EVENT.match(line)
        if not m:
            continue
        _, pid, tid, _, t, event, rest = m.groups()
        process_of[int(tid)] = int(pid)
        if event == "sched:sched_switch":
            f = dict(re.findall(r"(\w+)=(\S+)", rest))
            switches.append((float(t), f["prev_comm"], int(f["prev_pid"]), f["prev_state"][0], f["next_comm"], int(f["next_pid"])))
    if not switches:
        sys.exit(f"no sched_switch events in {path}")

    def kind(comm, tid):
        pid = process_of.get(tid, tid)
        if comm.startswith("actor"):
            return ("main" if pid == tid else "sub"), pid
        if comm.startswith("learner"):
            return "learner", pid
        if comm.startswith("swapper"):
            return "idle", 0
        return "other", pid

    pairs = collections.Counter()
    between_processes = 0
    for _, prev_comm, prev_tid, state, next_comm, next_tid in switches:
        (prev, prev_pid), (nxt, next_pid) = kind(prev_comm, prev_tid), kind(next_comm, next_tid)
        same = "same process" if prev_pid == next_pid else "another process"
        pairs[(prev, state, nxt, same)] += 1
        between_processes += prev_pid != next_pid and "idle" not in (prev, nxt)
    span = switches[-1][0] - switches[0][0]
    print(f"{'count':>6}  left  how  came in  whose")
    for (prev, state, nxt, same), n in pairs.most_common(20):
        print(f"{n:>6}  {prev:<7} {state}  {nxt:<8} {same}")
    print(f"{len(switches)} switches in {span:.2f} s, {between_processes} of them between processes")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "sched.txt")
