"""True plants outside cftlab's own compiled model: the robots integrated by another simulator.

:mod:`cftlab.plants.mujoco` holds :class:`~cftlab.plants.mujoco.MujocoNetwork`, N arms in one MuJoCo model,
stepped by MuJoCo's integrator between control samples (the ``mujoco`` extra). ``import cftlab`` does not
import it; importing the submodule is what needs the extra.
"""
