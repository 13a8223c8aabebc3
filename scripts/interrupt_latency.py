# SIGTERM/SIGINT -> exit latency of the stdin readers, blocked on an open empty pipe (docs/reliability.md).
# Usage: python3 scripts/interrupt_latency.py [BIN_DIR]
import subprocess, time, os, signal, tempfile, statistics
import sys
B=(sys.argv[1] if len(sys.argv) > 1 else 'build/bin') + '/'
tools={'binocle-measure':['-','-o','OUT/o.jsonl'],'binocle-disparity':['-','-o','OUT/d'],'binocle-stripes':['-','-o','OUT/o.jsonl'],
       'binocle-heading':['-'],'binocle-track':['-','-o','OUT/o.jsonl'],'binocle-avoid':['decide','-','-o','OUT/o.jsonl']}
allms=[]
for t,a in tools.items():
    ms=[]
    for i in range(5):
        d=tempfile.mkdtemp()
        args=[x.replace('OUT',d) for x in a]
        p=subprocess.Popen([B+t]+args,stdin=subprocess.PIPE,stdout=subprocess.DEVNULL,stderr=subprocess.DEVNULL)
        time.sleep(1.0)
        t0=time.monotonic(); p.send_signal(signal.SIGTERM if i%2==0 else signal.SIGINT); rc=p.wait(); dt=(time.monotonic()-t0)*1000
        left=os.listdir(d)
        ms.append(dt); allms.append(dt)
        assert rc==130 and not left,(t,rc,left)
    print(t, 'median %.1f ms worst %.1f ms'%(statistics.median(ms),max(ms)))
allms.sort()
print('all %d: median %.1f p95 %.1f worst %.1f ms'%(len(allms),statistics.median(allms),allms[int(0.95*(len(allms)-1))],allms[-1]))
