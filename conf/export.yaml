# geods export run=<train run dir> format=onnx|torchscript
# One self-contained policy file (float32) and policy.json; checked against the torch model before writing.
defaults:
  - deploy: default        # the deployed form exported (conf/deploy/; deploy=none: the trained field)
  - hydra: geods
  - override hydra/job_logging: none      # leave logging alone: each run logs to its log.txt
  - override hydra/hydra_logging: none
  - _self_

run: ???                   # the train run directory to export
format: onnx               # onnx (onnxruntime, C/C++/C#/Java/Python) | torchscript (torch.jit.load, libtorch)
check:                     # the file against the torch model, in float32, before anything is written
  states: 10000            # 40 % in the data box, 40 % in the box enlarged `far` times, 20 % around the attractor
  far: 10.0
  tolerance: 1.0e-5        # the largest relative error accepted in any region
  single: 50               # states also checked one at a time (batch of one)
  seed: 0
latency_calls: 2000        # single-state calls timed into metrics.json (p50, p99 in µs); 0: none
run_dir: null              # null: runs/export/<timestamp>_<train run name>_<format>
name: ""
