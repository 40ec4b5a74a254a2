# ga-tune best of benchmarks/runs/limo_synth_ga: fitness 1.60879 at evaluation 50
# params {"outlier_rejection_quantile": 0.955, "max_landmarks_near": 438, "max_landmarks_middle": 921, "max_landmarks_far": 909, "vegetation_weight": 0.809}
limo:
  outlier_rejection_quantile: 0.955
  max_landmarks_near: 438
  max_landmarks_middle: 921
  max_landmarks_far: 909
  vegetation_weight: 0.809
