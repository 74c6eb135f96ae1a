#!/usr/bin/env python3
"""Per-episode comparison of two runs of the same scenarios (e.g. a hardware-backend run against
the simulator's): for every cell and controller, the largest and the median |e_A - e_B| (mm) over
all episodes and variants, and how many differ by more than 1 mm.

Usage: scripts/compare-episodes.py RUN_A RUN_B   (run directories as `harness eval --out`
writes them; seed 0)."""
import csv,sys,glob,collections
ra,rb=sys.argv[1],sys.argv[2]
for f in sorted(glob.glob(f'{ra}/*/*/seed-0/episodes.csv')):
    g=f.replace(ra,rb)
    a=list(csv.DictReader(open(f))); b=list(csv.DictReader(open(g)))
    m=collections.defaultdict(list)
    for x,y in zip(a,b):
        assert x['controller']==y['controller'] and x['episode']==y['episode'] and x['variant']==y['variant']
        m[x['controller']].append(abs(float(x['e_m'])-float(y['e_m']))*1e3)
    for k,v in m.items():
        v.sort(); print(f.split('/')[-3],k,len(v),'max %.4f  median %.5f  n>1mm %d'%(v[-1],v[len(v)//2],sum(1 for t in v if t>1)))
