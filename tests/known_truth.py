"""A known truth for identification tests: the shipped BlueROV2 Heavy with
every parameter identify fits moved, and the parameters of a profile by
their SNAME names, read from the profile mapping itself (not from the
fit's own parameter list)."""

import numpy as np

from uuvctl.model.vehicle import load_profile

SNAME = {"linear_damping": ("X_u", "Y_v", "Z_w", "K_p", "M_q", "N_r"),
         "quadratic_damping": ("X_|u|u", "Y_|v|v", "Z_|w|w", "K_|p|p", "M_|q|q", "N_|r|r"),
         "added_mass": ("X_udot", "Y_vdot", "Z_wdot", "K_pdot", "M_qdot", "N_rdot")}


def perturbed(seed: int = 7) -> dict:
    """The shipped profile, each damping and added-mass coefficient, W - B
    and z_g scaled by a factor in [0.7, 1.3], and a CG moved 1-3 mm off the
    vertical axis (a zero has no relative error to recover)."""
    data, _ = load_profile("bluerov2_heavy")
    rng = np.random.default_rng(seed)
    for field in SNAME:
        data[field] = (np.array(data[field]) * rng.uniform(0.7, 1.3, 6)).tolist()
    data["buoyancy"] = data["weight"] - (data["weight"] - data["buoyancy"]) * rng.uniform(0.7, 1.3)
    x, y = rng.uniform(0.001, 0.003, 2) * rng.choice([-1, 1], 2)
    data["center_of_gravity"] = [float(x), float(y), data["center_of_gravity"][2] * rng.uniform(0.7, 1.3)]
    data["name"] = "truth"
    return data


def sname_values(data: dict) -> dict:
    """Every parameter identify may fit, by its SNAME name, from a profile mapping."""
    out = {name: data[field][i] for field, names in SNAME.items() for i, name in enumerate(names)}
    out["W-B"] = data["weight"] - data["buoyancy"]
    for i, axis in enumerate("xyz"):
        out[f"{axis}_g-{axis}_b"] = data["center_of_gravity"][i] - data["center_of_buoyancy"][i]
    out["thrust_scale"] = 1.0
    return out


def relative_errors(fit: dict, truth: dict) -> dict:
    """Relative error of each fitted parameter against the truth."""
    return {p["name"]: abs(p["value"] - truth[p["name"]]) / abs(truth[p["name"]])
            for p in fit["parameters"] if p["status"] == "fitted"}
