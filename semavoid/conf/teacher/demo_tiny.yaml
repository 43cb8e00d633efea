# A 16-channel TinyCNN fitted to the classical Hessian teacher (recipe fit_demo_teacher), shipped in the package.
name: tiny_cnn
width: 16
weights: demo-teacher
