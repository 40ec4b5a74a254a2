# ga-tune best of /work/main/benchmarks/runs/limo_synth_ga: fitness 1.41769 at evaluation 26
# params {"outlier_rejection_quantile": 0.978, "max_landmarks_near": 510, "max_landmarks_middle": 619, "max_landmarks_far": 695, "vegetation_weight": 0.728}
limo:
  outlier_rejection_quantile: 0.978
  max_landmarks_near: 510
  max_landmarks_middle: 619
  max_landmarks_far: 695
  vegetation_weight: 0.728
