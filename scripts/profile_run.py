#!/usr/bin/env python3
"""Profile a running Playroom run as a whole: CPU seconds per process and per update, context
switches, threads (and which of them burn CPU), over a window of SECONDS while it trains.

    python3 scripts/profile_run.py RUN_DIR SECONDS

RUN_DIR is the run's directory (its status.json gives the update counter). Standard library only;
reads /proc. Run it on an otherwise idle machine, after the run has warmed up."""
import os, time, sys, re
CLK = os.sysconf('SC_CLK_TCK')
def procs():
    out = {}
    for pid in os.listdir('/proc'):
        if not pid.isdigit(): continue
        try:
            cmd = open(f'/proc/{pid}/cmdline','rb').read().replace(b'\0',b' ').decode()
        except Exception: continue
        if 'target/release/' not in cmd: continue
        m = re.search(r'release/(\w+) (\w+)', cmd)
        if not m: continue
        name = m.group(1) + ' ' + m.group(2)
        if m.group(1)=='actor':
            mm = re.search(r'--id (\d+)', cmd); name = 'actor-'+mm.group(1)
        if 'launch' in cmd: name='launcher'
        try:
            st = open(f'/proc/{pid}/stat').read(); f = st[st.rfind(')')+2:].split()
            ut, stt = int(f[11]), int(f[12])
            s = open(f'/proc/{pid}/status').read()
            vcs = int(re.search(r'voluntary_ctxt_switches:\s+(\d+)', s).group(1))
            ncs = int(re.search(r'nonvoluntary_ctxt_switches:\s+(\d+)', s).group(1))
            thr = len(os.listdir(f'/proc/{pid}/task'))
            tcpu = {}
            for t in os.listdir(f'/proc/{pid}/task'):
                ts = open(f'/proc/{pid}/task/{t}/stat').read(); tf = ts[ts.rfind(')')+2:].split()
                tname = ts[ts.find('(')+1:ts.rfind(')')]
                tcpu[t] = (tname, int(tf[11])+int(tf[12]))
        except Exception: continue
        out[pid] = (name, ut, stt, vcs, ncs, thr, tcpu)
    return out
def metric(k):
    import json
    try: return json.load(open(os.path.join(sys.argv[1], 'status.json')))[k]
    except Exception: return float('nan')
dur = float(sys.argv[2])
a = procs(); u0 = metric('update'); t0=time.time()
time.sleep(dur)
b = procs(); u1 = metric('update'); dt=time.time()-t0
upd = u1-u0
print(f"window {dt:.1f}s updates {upd} -> {upd/dt:.2f} upd/s")
tot=0; rows=[]
for pid,(name,ut,st,v,n,thr,tc) in b.items():
    if pid not in a: continue
    _,ut0,st0,v0,n0,_,tc0 = a[pid]
    cpu=(ut-ut0+st-st0)/CLK; tot+=cpu
    busy=[(tn, (c - tc0.get(t,(tn,0))[1])/CLK) for t,(tn,c) in tc.items()]
    busy=[x for x in busy if x[1]>0.05]
    rows.append((name,cpu,(st-st0)/CLK,v-v0,n-n0,thr,busy))
rows.sort()
for name,cpu,sy,v,n,thr,busy in rows:
    print(f"{name:16s} cpu {cpu:6.2f}s ({cpu/dt*100:5.1f}%) sys {sy:5.2f}s  per-update {cpu/max(upd,1)*1000:6.1f} ms  vcs/s {v/dt:7.1f} nvcs/s {n/dt:6.1f} threads {thr:3d} busy {busy}")
print(f"total cpu {tot:.1f}s over {dt:.1f}s = {tot/dt:.2f} cores; per update {tot/max(upd,1)*1000:.0f} ms")
