# SLURM cluster sweeps through the submitit launcher; adjust partition/account for your cluster.
defaults:
  - submitit_slurm
timeout_min: 240
cpus_per_task: 4
mem_gb: 16
nodes: 1
tasks_per_node: 1
gpus_per_node: 0
partition: null
array_parallelism: 64
