"""Training with the circuits in the loop: the 784 x 10 SGD with the extracted behaviour of the
transistor-level neuron and feedback (:mod:`cosim.cosimulation.behavioural`) and the weights in
synapse device models (:mod:`cosim.devices.synapse`).

- :mod:`cosim.circuit_training.kernels`: the numba epoch kernels (dense and lazy) and the device write;
- :mod:`cosim.circuit_training.loop`: configurations, the training run, the command's orchestration;
- :mod:`cosim.circuit_training.tables`: the table of rows (ideal, circuits, each device effect, ...).
"""
