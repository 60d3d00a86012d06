"""The multibody robot: its Pinocchio model, the catalogue of robots, the whole-body controller
(centroidal-momentum QP in ProxSuite), the contact simulator and the swing-foot trajectory.

* :mod:`.model` — :class:`~pinwalk.multibody.model.Robot`, a planar robot built from a URDF
  (``load_robot``): immutable Pinocchio model, frames, limits, postures;
* :mod:`.catalogue` — which robots exist (seven_link, talos, talos_legs) and how to reduce
  each to the sagittal plane, with their Froude-scaled gait;
* :mod:`.wbc` — :class:`~pinwalk.multibody.wbc.WholeBodyController`;
* :mod:`.simulator` — :class:`~pinwalk.multibody.simulator.Simulator` (unilateral contact,
  Coulomb friction, impacts);
* :mod:`.swing` — the swing-foot trajectory.

Nothing here imports a stabilizer or a plant (``tests/test_layout.py``).
"""
