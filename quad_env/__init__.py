"""quad_env: the quadrotor model (5) of the ARPTNSMC paper, its references, disturbances,
closed-loop simulator, metrics and Gymnasium environments."""

__version__ = "0.1.0"
