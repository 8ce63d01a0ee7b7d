"""A gabion impact of your own: boulder speed, mass and impact height on a basket you size.

    python examples/03_custom_gabion_impact.py --speed 8 --mass 50 --height 0.4
    python examples/03_custom_gabion_impact.py --short        # a small basket, a few seconds

The scene is :mod:`prism.scenes.gabion` driven through its parameters (``GabionSetup``): the
basket is filled with rigid stones, released to settle, and hit by a rigid boulder moving along +x
(the front face is x = 0). The full run is the scene's quick basket (welded square mesh, 0.1 m
cells, 1.0 x 0.5 x 1.0 m; about a minute); ``--short`` uses a 0.5 x 0.4 x 0.4 m basket and a short
impact. The boulder's direction is along +x in this scene; speed, mass and the height of its
centroid are free. The script prints the front-face deformation, the boulder's penetration and
rebound, the peak contact force and where the boulder's kinetic energy went.
"""
import argparse
import dataclasses

from prism.scenes.gabion import QUICK, run_gabion


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=None, help="boulder speed [m/s] (8; --short: 6)")
    ap.add_argument("--mass", type=float, default=None, help="boulder mass [kg] (50; --short: 20)")
    ap.add_argument("--height", type=float, default=None,
                    help="height of the boulder's centroid [m] (default: mid-height of the basket)")
    ap.add_argument("--short", action="store_true", help="small basket and a 5 ms impact")
    a = ap.parse_args(argv)

    speed = a.speed if a.speed is not None else (6.0 if a.short else 8.0)
    mass = a.mass if a.mass is not None else (20.0 if a.short else 50.0)
    # the boulder's size grows with its mass: it must fit between the ground and the basket's top
    setup = dataclasses.replace(QUICK, boulder_speed=speed, boulder_mass=mass, boulder_height=a.height)
    if a.short:
        setup = dataclasses.replace(setup, length=0.5, depth=0.4, height=0.4, stone_d_min=0.12,
                                    stone_d_max=0.16, fill_settle_time=0.05, settle_time=0.005,
                                    impact_time=0.005)
    r = run_gabion(setup, progress=True)   # fill, settle, impact; results in SI units
    en = r["energy"]
    print(f"basket: {r['basket_nodes']} wire nodes, {r['basket_wires']} wires; {r['n_stones']} stones "
          f"({r['stone_mass']:.1f} kg, porosity {r['porosity']:.3f})")
    print(f"boulder {r['boulder_mass']:.1f} kg at {speed} m/s: kinetic energy {en['boulder_kinetic_initial']:.1f} J")
    print(f"front-face deformation {setup.impact_time:.3f} s after contact: {r['deformation_at_end'] * 1e3:.1f} mm "
          f"(maximum {r['max_deformation'] * 1e3:.1f} mm)")
    print(f"penetration {r['penetration'] * 1e3:.1f} mm, boulder v_x at the end {r['rebound_velocity']:+.2f} m/s, "
          f"peak contact force {r['peak_contact_force'] / 1e3:.1f} kN")
    print(f"wires yielded {r['yielded_wires']}, broken {r['broken_wires']}")
    for k in ("boulder_kinetic_final", "contact_elastic_change", "gravel_kinetic_change", "wire_kinetic_change", "wire_elastic_change",
              "wire_plastic_work", "other_dissipation", "gravity_potential_change"):
        print(f"  {k:26s} {en[k]:10.2f} J")
    print(f"energy balance error {en['balance_error']:+.3f} J ({en['balance_error_relative']:.1e} of the boulder's)")


if __name__ == "__main__":
    main()
