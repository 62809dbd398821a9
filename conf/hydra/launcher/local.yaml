# submitit on this machine (same code path as SLURM, no cluster): used by the sweep test.
defaults:
  - submitit_local
timeout_min: 60
cpus_per_task: 1
