# The README's anchor row (issue 13): a numpy re-implementation of scikit-learn's
# MLPRegressor defaults with the paper's layers (100, 100, 100): ReLU, Adam lr 1e-3, batch 200,
# alpha 1e-4, max_iter 200, tol 1e-4, n_iter_no_change 10, Glorot-uniform initialisation;
# inputs and outputs standardised with the training split's statistics; seeded 80/10/10 splits.
# Usage: python3 scripts/anchor_mlp.py [SEEDS]   (numpy only; prints test MAE per seed, px)
import numpy as np, sys
import os
root=os.environ.get('SANDSERVO_REAL_DATA', os.path.join(os.path.dirname(__file__), '..', '..', 'shared', 'real'))
U=np.loadtxt(os.path.join(root,'triplets','U_push_contours_V3.txt')); Y=np.loadtxt(os.path.join(root,'triplets','Y_push_V3.txt'))
def run(seed):
    rng=np.random.default_rng(seed); n=len(U); idx=rng.permutation(n)
    ntr=int(round(.8*n)); nva=int(round(.1*n)); tr=idx[:ntr]; te=idx[ntr+nva:]
    mx,sx=U[tr].mean(0),U[tr].std(0); my,sy=Y[tr].mean(0),Y[tr].std(0)
    X,T=(U[tr]-mx)/sx,(Y[tr]-my)/sy; sizes=[40,100,100,100,4]
    W=[];B=[]
    for a,b in zip(sizes[:-1],sizes[1:]):
        bound=np.sqrt(6/(a+b)); W.append(rng.uniform(-bound,bound,(a,b))); B.append(rng.uniform(-bound,bound,b))
    params=W+B; m=[np.zeros_like(p) for p in params]; v=[np.zeros_like(p) for p in params]; t=0
    best=np.inf; noimp=0; alpha=1e-4; lr=1e-3
    for ep in range(200):
        perm=rng.permutation(len(X)); tot=0
        for s in range(0,len(X),200):
            bi=perm[s:s+200]; x=X[bi]; y=T[bi]; nb=len(bi)
            acts=[x]
            for i in range(4):
                z=acts[-1]@W[i]+B[i]; acts.append(np.maximum(z,0) if i<3 else z)
            d=(acts[-1]-y)/nb
            loss=((acts[-1]-y)**2).mean()/2 + alpha/(2*nb)*sum((w**2).sum() for w in W)
            tot+=loss*nb
            gW=[None]*4; gB=[None]*4
            for i in range(3,-1,-1):
                gW[i]=acts[i].T@d + alpha*W[i]/nb; gB[i]=d.sum(0)
                if i>0: d=(d@W[i].T)*(acts[i]>0)
            grads=gW+gB; t+=1
            for k,(p,g) in enumerate(zip(params,grads)):
                m[k]=0.9*m[k]+0.1*g; v[k]=0.999*v[k]+0.001*g*g
                lr_t=lr*np.sqrt(1-0.999**t)/(1-0.9**t)
                p-=lr_t*m[k]/(np.sqrt(v[k])+1e-8)
        tot/=len(X)
        if tot>best-1e-4: noimp+=1
        else: noimp=0
        best=min(best,tot)
        if noimp>10: break
    h=(U[te]-mx)/sx
    for i in range(4):
        h=h@W[i]+B[i]; h=np.maximum(h,0) if i<3 else h
    return np.abs(h*sy+my-Y[te]).mean(0), ep
res=[]
for seed in range(int(sys.argv[1]) if len(sys.argv)>1 else 5):
    mae,ep=run(seed); res.append(mae); print(seed, ep, np.round(mae,2), flush=True)
r=np.array(res); print('mean', np.round(r.mean(0),2), 'std', np.round(r.std(0),2))
