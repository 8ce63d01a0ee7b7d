"""Read a trajectory back and plot its energies against time (matplotlib).

    python examples/01_rocks_in_a_box.py --output box.h5
    python examples/04_plot_energies.py box.h5 --png energies.png

    python examples/04_plot_energies.py --short --png energies.png   # makes its own short run

Every trajectory file keeps one row per frame of every energy term of ``Simulation.energies()``
(``/energy`` in the HDF5 file) beside the node positions, velocities, rotations and bond states
(``/frames``). ``read_trajectory`` returns them as NumPy arrays; ``load_state`` rebuilds the
state of one frame, from which a run can be resumed.
"""

import numpy as np

from prism.io import load_state, read_trajectory
from prism_plot import box_trajectory, trajectory_arguments   # examples/prism_plot.py


def main(argv=None):
    a = trajectory_arguments(__doc__, "energies.png", argv)
    path = a.trajectory or box_trajectory(a.short)   # example 01's run when no file is given

    traj = read_trajectory(path)
    t, en = traj.energy["time"], traj.energy
    print(f"{path}: scene {traj.attrs.get('scene', '')!r}, {traj.n_frames} frames, "
          f"{traj.model['node_mass'].size} nodes, dt = {traj.attrs['dt']:.3e} s")
    kinetic = en["kinetic_translational"] + en["kinetic_rotational"]
    elastic = en["bond_elastic"] + en["contact_elastic"]
    potential = en["gravity_potential"] - en["gravity_potential"][0]
    print(f"last frame t = {t[-1]:.4f} s: kinetic {kinetic[-1]:.4f} J, dissipated {en['dissipated'][-1]:.4f} J, "
          f"balance {en['balance'][-1]:+.3e} J (largest |balance| {np.abs(en['balance']).max():.3e} J)")
    last = load_state(path)                       # the State of the last frame
    print(f"last state: step {last.step}, centre height of the nodes {last.pos[:, 2].mean():.4f} m")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.plot(t, kinetic, label="kinetic")
    ax.plot(t, elastic, label="elastic (bonds + contacts)")
    ax.plot(t, potential, label="gravity potential − initial")
    ax.plot(t, en["dissipated"], label="dissipated (friction, damping)")
    ax.plot(t, en["balance"], "k--", label="balance error")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("energy [J]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(a.png, dpi=100)
    print(f"wrote {a.png}")


if __name__ == "__main__":
    main()
