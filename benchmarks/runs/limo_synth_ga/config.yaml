target: limo
target_options:
  sequences:
  - /work/main/data/synth/t01
  - /work/main/data/synth/t04
  - /work/main/data/synth/t01b
  - /work/main/data/synth/t04b
  metric: kitti
  lengths:
  - 50.0
  - 100.0
  max_frames: 80
  limo_set: []
space:
  outlier_rejection_quantile:
    type: float
    low: 0.0
    high: 1.0
    step: 0.001
  max_landmarks_near:
    type: int
    low: 0
    high: 999
    step: 1
  max_landmarks_middle:
    type: int
    low: 0
    high: 999
    step: 1
  max_landmarks_far:
    type: int
    low: 0
    high: 999
    step: 1
  vegetation_weight:
    type: float
    low: 0.0
    high: 1.0
    step: 0.001
bits: null
mode: steady-state
population: 16
generations: 5
pairs: 4
elitism: 1
pressure: 1.5
swap: 0.5
mutation_rate: 0.1
seed: 1
seeds_per_eval: 2
reevaluate: false
executor: process
workers: 2
dask_address: null
timeout: 1800.0
