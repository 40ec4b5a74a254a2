# ga-tune best of /work/main/benchmarks/runs/limo_synth_ga: fitness 5.04124 at evaluation 0
# params {"outlier_rejection_quantile": 0.821, "max_landmarks_near": 474, "max_landmarks_middle": 943, "max_landmarks_far": 938, "vegetation_weight": 0.064}
limo:
  outlier_rejection_quantile: 0.821
  max_landmarks_near: 474
  max_landmarks_middle: 943
  max_landmarks_far: 938
  vegetation_weight: 0.064
