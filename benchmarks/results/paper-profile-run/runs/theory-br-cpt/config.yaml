env: auction
env_kwargs:
  n_bidders: 2
  v_max: 100
  mode: competitive
variant: distributional
agents:
- alpha: 0.88
  beta: 0.88
  lam: 2.25
  gamma: 0.61
  delta: 0.69
  weighting: tk
- policy: bne
visibility: all
iterations: 100
num_envs: 64
steps_per_iteration: 8
updates_per_iteration: 100
batch_size: 256
buffer_size: 50000
lr_actor: 0.0003
lr_critic: 0.0003
gamma: 0.99
tau: 0.01
hidden:
- 256
- 256
actor_warmup: 0
preact_limit: 2.0
average_actor_from: null
average_actor_of: weights
sigma_start: 0.3
sigma_end: 0.05
nu: 1.0
min_terminal: 2
exp_clip: 10.0
grad_clip: null
adaptive:
  kappa: 0.001
  rho: 0.001
  freeze_iterations: 20
  update_every: 10
  lr: 1.0
n_quantiles: 64
huber_kappa: 1.0
critic_input: own
distribution: mixture
n_atoms: 8
mixture_loss: crps
cpt_outcome: episode
seeds:
- 0
- 1
- 2
- 3
- 4
- 5
- 6
- 7
- 8
- 9
device: cpu
threads: 1
checkpoint_every: 10
tensorboard: false
compile: true
