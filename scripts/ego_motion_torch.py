"""Diagnostic (see results/cpu/findings.md): how long the ego-motion plateau lasts for a
world-model-like network on data/cpu/id_easy, in PyTorch, outside the Playroom code.
Usage: .venv/bin/python scripts/ego_motion_torch.py late|early STEPS LR [ego]
  late  = our architecture (per-frame encoder, latents concatenated);
  early = the three frames stacked as 9 channels into a shallower CNN;
  ego   = put the loss on the two ego-motion dimensions only (instead of the mean over all 8)."""
import sys, json, numpy as np, torch, torch.nn as nn, torch.nn.functional as F, time
sys.path.insert(0, 'scripts')
from playroom_torch import Encoder, mlp, run_mlp
torch.manual_seed(0); torch.set_num_threads(2)
d='data/cpu/id_easy/'
fr=torch.from_numpy(np.fromfile(d+'frames.u8',dtype=np.uint8).reshape(-1,3,64,64,3))
ma=torch.from_numpy(np.fromfile(d+'masked_actions.f32',dtype=np.float32).reshape(-1,2,8))
N=fr.shape[0]; tr=N-800
mode=sys.argv[1]; steps=int(sys.argv[2]); lr=float(sys.argv[3]); ego_only=len(sys.argv)>4 and sys.argv[4]=='ego'
ch=[8,8,8,8,16,16,16,16,32,32,32,32]
class Late(nn.Module):
    def __init__(s):
        super().__init__(); s.enc=Encoder(ch,128,64,64); s.id=mlp(3*128+8,128,3*8)
    def forward(s,f,aprev):
        B=f.shape[0]; _,z=s.enc(f.flatten(0,1)); z=z.view(B,3,-1)
        return run_mlp(s.id, torch.cat([z[:,0],z[:,1],z[:,2],aprev],1)).view(B,8,3)
class Early(nn.Module):
    def __init__(s):
        super().__init__()
        layers=[]; cin=9
        for i,c in enumerate(ch[:8]):
            layers.append(nn.Conv2d(cin,c,3,padding=1)); cin=c
        s.convs=nn.ModuleList(layers); s.id=mlp(16*4*4+8,128,24)
    def forward(s,f,aprev):
        B=f.shape[0]; x=f.permute(0,1,4,2,3).reshape(B,9,64,64).float()/255
        for i,c in enumerate(s.convs):
            x=F.relu(c(x))
            if i%2==1: x=F.max_pool2d(x,2,2,ceil_mode=True)
        return run_mlp(s.id, torch.cat([x.flatten(1),aprev],1)).view(B,8,3)
m=Late() if mode=='late' else Early()
opt=torch.optim.Adam(m.parameters(), lr=lr)
t0=time.time()
for step in range(steps+1):
    idx=torch.randint(0,tr,(32,))
    lg=m(fr[idx], ma[idx,0]); a=ma[idx,1]; tgt=(a>-0.1).long()+(a>0.1).long()
    dims=slice(0,2) if ego_only else slice(0,8)
    loss=F.cross_entropy(lg[:,dims].reshape(-1,3), tgt[:,dims].reshape(-1))
    opt.zero_grad(); loss.backward()
    for p in m.parameters():
        if p.grad is not None: p.grad.clamp_(-1,1)
    opt.step()
    if step%100==0:
        with torch.no_grad():
            acc=[]
            for s0 in range(tr,N,200):
                lg=m(fr[s0:s0+200], ma[s0:s0+200,0]); a=ma[s0:s0+200,1]; tgt=(a>-0.1).long()+(a>0.1).long()
                acc.append((lg.argmax(-1)==tgt).float()[:,:2].sum(0))
            acc=torch.stack(acc).sum(0)/800
        print(mode, step, 'loss %.4f'%loss.item(), 'v_fwd %.3f v_th %.3f'%(acc[0],acc[1]), '%.0fs'%(time.time()-t0), flush=True)
