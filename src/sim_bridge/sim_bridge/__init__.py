"""PyBullet stand-in for the Franka Panda cell and RealSense D415, and its bridge node."""
