#!/usr/bin/env python3
"""`vigil eval --method robust` over the exported datasets (normal and the dim / lamp-off sets;
--anom adds the dim sets with anomalies): per-world FP, FN, total (means over the images with
anomalies, as `vigil anomaly-eval`) and false-alarm images (docs/anomaly.md "Robust").
usage: scripts/robust_eval.py [config.toml] [--anom] [--tag name]
env: VIGIL (binary), DATASETS (folder of the exported sets), OUT (JSON folder), J (parallel runs)"""
import json, subprocess, sys, os, tempfile, concurrent.futures as cf
B=os.environ.get('VIGIL','build/release/app/vigil')
D=os.environ.get('DATASETS','/work/anomaly-eval/datasets')
OUT=os.environ.get('OUT') or tempfile.mkdtemp(prefix='robust-eval-')
args=sys.argv[1:]
cfg=None; anom='--anom' in args; tag='r'
for i,a in enumerate(args):
    if a.endswith('.toml'): cfg=a
    if a=='--tag': tag=args[i+1]
sets=['normal']+[f'{w}-{l}' for w in ('lab','corridor','office') for l in ('dim','lamp-off')]
if anom: sets+=[f'{w}-dim-anomalies' for w in ('lab','corridor','office')]
def run(s):
    out=os.path.join(OUT,f'{tag}-{s}.json')
    cmd=[B,'eval','--dataset',f'{D}/{s}','--method','robust','--json',out]
    if cfg: cmd+=['--config',cfg]
    subprocess.run(cmd,check=True,stdout=subprocess.DEVNULL,stderr=subprocess.DEVNULL)
    return s,json.load(open(out))
with cf.ThreadPoolExecutor(int(os.environ.get('J','2'))) as ex:
    res=dict(ex.map(run,sets))
def agg(imgs):
    a=[i for i in imgs if i['truth_pixels']>0]
    z=[i for i in imgs if i['truth_pixels']==0]
    fp=sum(i['fp_norm'] for i in a)/max(1,len(a)); fn=sum(i['fn_norm'] for i in a)/max(1,len(a))
    fa=sum(1 for i in z if i['fp']>0)
    ms=sorted(i['ms'] for i in imgs); med=ms[len(ms)//2] if ms else 0
    return len(a),fp,fn,fa,len(z),med
tgt={'lab':0.48,'corridor':0.22,'office':0.52}
line=[]
for w in ('lab','corridor','office'):
    n,fp,fn,fa,nz,med=agg([i for i in res['normal']['images'] if i['environment']==w])
    print(f'{w:9s} n={n:3d} FP={fp:.3f} FN={fn:.3f} total={fp+fn:.3f} (tgt {tgt[w]}) FA={fa}/{nz} ms~{med:.1f}')
    line.append(f'{fp+fn:.3f}')
for s in sets[1:]:
    n,fp,fn,fa,nz,med=agg(res[s]['images'])
    extra=f' total={fp+fn:.3f} FP={fp:.3f} FN={fn:.3f}' if n else ''
    print(f'{s:22s} FA={fa}/{nz} ({100*fa/max(1,nz):.1f}%){extra}')
    line.append(f'{fa}')
ms=sorted(i['ms'] for r in res.values() for i in r['images'])
q=lambda f: ms[min(len(ms)-1,int(f*(len(ms)-1)))]
print(f'time per image over all {len(ms)} images: median {q(0.5):.2f} ms, 90th percentile {q(0.9):.2f}, 99th {q(0.99):.2f}')
print('SUMMARY',tag,' '.join(line))
