# Periodic DMP: baseline = data mean, amplitude 1 reproduces the demonstration; the
# frequency is estimated from the data (FFT peak refined by least squares).
_target_: motionlatent.dmp.PeriodicDMP
num_basis: 50
a_v: 25.0
