import numpy as np, sys
for run in sys.argv[1:]:
    d=np.load(run+'/data-0.npz')
    obs, o1, act, L = d['obs'], d['obs_next_stage'], d['actions'], d['episode_lengths']
    # target: removed dims 6 (qpos leg_left) and 15 (qvel leg_left)
    y = obs[:, [6, 15]]
    # previous step features (within episodes): shift by one, first step of an episode uses itself
    starts = np.cumsum(np.concatenate([[0], L[:-1]])).astype(int)
    prev = np.arange(len(obs)) - 1
    prev[starts] = starts
    prev2 = prev[prev]
    aprev = act[prev]; aprev[starts] = 0
    ntr = int(sum(L[:8]))
    def r2(X):
        X = np.hstack([X, np.ones((len(X),1))])
        m, s = X[:ntr].mean(0), X[:ntr].std(0)+1e-8; s[-1]=1; m[-1]=0
        Xs=(X-m)/s
        w=np.linalg.solve(Xs[:ntr].T@Xs[:ntr]+1e-3*np.eye(X.shape[1]), Xs[:ntr].T@y[:ntr])
        e=y[ntr:]-Xs[ntr:]@w
        return 1-e.var(0)/y[ntr:].var(0)
    print(run, 'n=',len(obs))
    print('  linear  s_t          ', r2(o1))
    print('  linear  s_t,s_t-1,a  ', r2(np.hstack([o1, o1[prev], aprev])))
    print('  linear  +s_t-2       ', r2(np.hstack([o1, o1[prev], o1[prev2], aprev, act[prev2]])))
    # quadratic features of s_t
    q = np.hstack([o1, (o1[:,:,None]*o1[:,None,:]).reshape(len(o1),-1)])
    print('  quadratic s_t        ', r2(q))
    qh = np.hstack([q, o1[prev], aprev])
    print('  quadratic s_t + hist ', r2(qh))
