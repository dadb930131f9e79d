env: spread
env_kwargs:
  n_agents: 2
  n_landmarks: 2
  reward: cover
  max_steps: 100
variant: observability
agents:
- alpha: 0.65
  beta: 0.65
  lam: 2.8
  gamma: 0.61
  delta: 0.69
  weighting: tk
  w_plus_const: 0.25
  w_minus_const: 0.75
- alpha: 0.65
  beta: 0.65
  lam: 2.8
  gamma: 0.61
  delta: 0.69
  weighting: tk
  w_plus_const: 0.25
  w_minus_const: 0.75
visibility: all
iterations: 100
num_envs: 10
steps_per_iteration: 100
updates_per_iteration: 100
batch_size: 128
buffer_size: 200000
lr_actor: 0.0001
lr_critic: 0.001
gamma: 0.99
tau: 0.01
hidden:
- 128
- 128
actor_warmup: 0
preact_limit: null
average_actor_from: null
average_actor_of: weights
sigma_start: 0.9
sigma_end: 0.1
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
distribution: quantile
n_atoms: 8
mixture_loss: crps
cpt_outcome: episode
seeds:
- 0
- 1
- 2
- 3
- 4
device: cpu
threads: 1
checkpoint_every: 10
tensorboard: false
compile: auto
