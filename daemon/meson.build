# daemon: converged and the denoiser/estimator library (issues 3-5).
