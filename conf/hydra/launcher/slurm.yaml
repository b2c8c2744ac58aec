# @package hydra.launcher
# SLURM through submitit for the table sweeps (geods reproduce / geods lasa):
#   pip install hydra-submitit-launcher        (or: pip install -e '.[slurm]')
#   geods reproduce sweep.launcher=slurm sweep.extra='[hydra.launcher.partition=cpu]'
# Each job is one training run (+ evaluation) on one CPU core; finished jobs are reused, so
# resubmitting the same command after a pre-emption only runs what is missing. The jobs directory
# (jobs_dir, default runs/tables/jobs) must be on a file system the nodes share (with flock support:
# a job runs while its process holds the job folder's lock, so two sweeps never run one job twice).
# sweep.launcher=submitit_local runs this path (submitit pickling each job to a process of its own)
# on this machine, sweep.n_jobs jobs at a time: the plugin's local executor, nothing to configure.
defaults:
  - submitit_slurm
  - _self_

timeout_min: 120           # minutes per job: well above one EF training at the paper's budget on one core
cpus_per_task: 1
tasks_per_node: 1
mem_gb: 4
nodes: 1
array_parallelism: 64      # jobs running at once
partition: null            # your cluster's partition (account, qos, gres, ...: hydra.launcher.<key>=… in sweep.extra)
name: geods-tables
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
