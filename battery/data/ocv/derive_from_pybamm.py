"""Dev-time script (run once, its output committed): the OCV tables of the chemistry bank.

Each table is the cell OCV of one of PyBaMM's published parameter sets,
U_p(y(z)) - U_n(x(z)), along the straight stoichiometry path between the set's 0 % and
100 % SOC limits (x_0, x_100, y_100, y_0 from pybamm.lithium_ion.get_min_max_stoichiometries,
the electrode SOH solve between the set's voltage cut-offs). PyBaMM is a test dependency,
not a runtime one: the estimator reads the TOML files this writes.

    .venv/bin/python battery/data/ocv/derive_from_pybamm.py

Never Chen2020, OKane2022 or ORegan2022: those are the LG M50 cell the tests use as the
truth (tests/battery/pybamm_truth.py); a bank holding it would check the filter against
itself.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pybamm

HERE = Path(__file__).resolve().parent
# set name -> (file name, chemistry and cell, the publication PyBaMM cites for the set)
SETS = {
    "Marquis2019": ("marquis2019_lco", "LiCoO2 / graphite (Kokam SLPB78205130H pouch)",
                    "S. G. Marquis, V. Sulzer, R. Timms, C. P. Please and S. J. Chapman, "
                    "An asymptotic derivation of a single particle model with electrolyte, "
                    "J. Electrochem. Soc. 166, A3693-A3706, 2019"),
    "Ai2020": ("ai2020_lco", "LiCoO2 / graphite (Enertech pouch)",
               "W. Ai, L. Kraft, J. Sturm, A. Jossen and B. Wu, Electrochemical thermal-"
               "mechanical modelling of stress inhomogeneity in lithium-ion pouch cells, "
               "J. Electrochem. Soc. 167, 013512, 2019"),
    "Mohtat2020": ("mohtat2020_nmc532", "NMC532 / graphite (pouch)",
                   "P. Mohtat, S. Lee, V. Sulzer, J. B. Siegel and A. G. Stefanopoulou, "
                   "Differential expansion and voltage model for Li-ion batteries at "
                   "practical charging rates, J. Electrochem. Soc. 167, 110561, 2020"),
    "Ecker2015": ("ecker2015_nmc", "NMC / graphite (Kokam SLPB 75106100)",
                  "M. Ecker, T. K. D. Tran, P. Dechent, S. Kaebitz, A. Warnecke and D. U. "
                  "Sauer, Parameterization of a physico-chemical model of a lithium-ion "
                  "battery: I. Determination of parameters, J. Electrochem. Soc. 162, "
                  "A1836-A1848, 2015"),
    "NCA_Kim2011": ("kim2011_nca", "NCA / graphite (pouch, nominal design)",
                    "G.-H. Kim, K. Smith, K.-J. Lee, S. Santhanagopalan and A. Pesaran, "
                    "Multi-domain modeling of lithium-ion batteries encompassing "
                    "multi-physics in varied length scales, J. Electrochem. Soc. 158, "
                    "A955-A969, 2011"),
    "Prada2013": ("prada2013_lfp", "LiFePO4 / graphite",
                  "E. Prada, D. Di Domenico, Y. Creff, J. Bernard, V. Sauvant-Moynot and F. "
                  "Huet, A simplified electrochemical and thermal aging model of LiFePO4-"
                  "graphite Li-ion batteries: power and capacity fade simulations, "
                  "J. Electrochem. Soc. 160, A616, 2013"),
    "Ramadass2004": ("ramadass2004_lco", "LiCoO2 / graphite",
                     "P. Ramadass, B. Haran, P. M. Gomadam, R. White and B. N. Popov, "
                     "Development of first principles capacity fade model for Li-ion cells, "
                     "J. Electrochem. Soc. 151, A196, 2004"),
}
# dense where OCV curves bend (both ends), every 2.5 % between
SOC = np.unique(np.round(np.concatenate((np.arange(0.0, 0.1, 0.01), np.arange(0.1, 0.9, 0.025),
                                         np.arange(0.9, 1.0001, 0.01))), 6))


def _ocp(values: pybamm.ParameterValues, key: str, sto: np.ndarray) -> np.ndarray:
    fn = values[key]
    temperature = pybamm.Scalar(values["Reference temperature [K]"])
    out = []
    for s in sto:
        try:
            expr = fn(pybamm.Scalar(float(s)))
        except TypeError:  # some OCPs take the temperature too
            expr = fn(pybamm.Scalar(float(s)), temperature)
        out.append(float(np.asarray(values.evaluate(expr)).ravel()[0]))
    return np.array(out)


def derive(set_name: str) -> tuple[np.ndarray, tuple[float, float, float, float], tuple[float, float]]:
    values = pybamm.ParameterValues(set_name)
    x0, x100, y100, y0 = (float(a) for a in pybamm.lithium_ion.get_min_max_stoichiometries(values))
    x = x0 + SOC * (x100 - x0)
    y = y0 + SOC * (y100 - y0)
    v = _ocp(values, "Positive electrode OCP [V]", y) - _ocp(values, "Negative electrode OCP [V]", x)
    cut = (float(values["Lower voltage cut-off [V]"]), float(values["Upper voltage cut-off [V]"]))
    return v, (x0, x100, y100, y0), cut


def write(set_name: str) -> None:
    stem, chemistry, paper = SETS[set_name]
    v, (x0, x100, y100, y0), (v_lo, v_hi) = derive(set_name)
    if not np.all(np.diff(v) > 0.0):
        bad = SOC[1:][np.diff(v) <= 0.0]
        raise SystemExit(f"{set_name}: OCV not strictly increasing at SOC {bad}")
    text = f"""# OCV(SOC) of another chemistry, for the estimator's bank of OCV curves
# (battery.ocv_bank): {chemistry}.
#
# Source: PyBaMM's "{set_name}" parameter set (pybamm {pybamm.__version__}), from
{textwrap.fill(paper + ".", 88, initial_indent="# ", subsequent_indent="# ")}
# Derived by battery/data/ocv/derive_from_pybamm.py: the cell OCV U_p(y) - U_n(x) at the
# reference temperature, along the stoichiometry path between the set's 0 % and 100 % SOC
# (PyBaMM's electrode SOH solve between its cut-offs {v_lo} / {v_hi} V):
#   x (negative) = {x0:.6f} + z ({x100:.6f} - {x0:.6f}),  y (positive) = {y0:.6f} + z ({y100:.6f} - {y0:.6f}).
# Nothing is fitted; the values are rounded to 0.1 mV.

name = "{stem}"
chemistry = "{chemistry}"
parameter_set = "{set_name}"

[ocv]
soc = [{", ".join(f"{z:g}" for z in SOC)}]
voltage_v = [{", ".join(f"{u:.4f}" for u in v)}]
"""
    (HERE / f"{stem}.toml").write_text(text)
    print(f"{stem}: {v[0]:.3f} .. {v[-1]:.3f} V")


if __name__ == "__main__":
    for name in SETS:
        write(name)
