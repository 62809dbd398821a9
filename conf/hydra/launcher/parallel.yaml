# Local parallel sweeps: Hydra's joblib launcher, one process per job (2 cores here).
defaults:
  - joblib
n_jobs: 2
backend: loky
