"""A complete GADGET-4 parameter file for an exported particle case.

GADGET-4 (Springel et al. 2021) reads a plain ``Tag value`` file and stops on a
missing or an unknown tag, so the file names exactly the tags its compile-time
options ask for.  The build it matches (docs/peers.md) has the options
``SELFGRAVITY ISOTHERM_EQS ADAPTIVE_HYDRO_SOFTENING NO_SHEAR_VISCOSITY_LIMITER
DOUBLEPRECISION=1 OUTPUT_IN_DOUBLEPRECISION`` and the default six particle
types, cubic-spline kernel and one-sided tree.  How each value follows from
the case:

- units: cgs (``UnitLength_in_cm = UnitMass_in_g = UnitVelocity_in_cm_per_s =
  1``) with ``GravityConstantInternal`` set to sphgrid's G (GADGET-4's own
  value, 6.6738e-8, would differ by 3e-5);
- EOS: with ``ISOTHERM_EQS`` GADGET-4 has gamma = 1 and P = A rho, where A is
  the ``InternalEnergy`` of the initial conditions, so the export writes
  u = c_s^2 (``interop.gadget``);
- neighbours: GADGET's H (support radius) solves (4 pi / 3) H^3 rho = DesNumNgb
  m to within ``MaxNumNgbDeviation``; sphgrid's (2h)^3 relation is the same
  with ``sph.n_neigh``;
- time steps: GADGET's Courant step is 2 C H / v_sig with v_sig = 2 c_s at
  rest, i.e. 2 C h / c_s; sphgrid's is ``sph.courant`` h / c_s, so
  ``CourantFac = sph.courant / 2``.  Its gravity step sqrt(2 eta eps / |a|)
  uses the Plummer-equivalent softening eps = support / 2.8 = 2h / 2.8;
  sphgrid's is ``sph.force_factor`` sqrt(h / |a|), so
  ``ErrTolIntAccuracy = force_factor^2 2.8 / 4``;
- gravity: the Barnes-Hut opening angle (``TypeOfOpeningCriterion 0``,
  ``ErrTolTheta = sph.theta``); gas softening adaptive, its support equal to the
  SPH support (``GasSoftFactor = 1``: GADGET-4 compares ``GasSoftFactor`` Hsml
  with the class's 2.8 eps), in 64 logarithmic classes from 2 ``sph.h_min``
  with ratio ``SOFT_SPACING`` (each particle's softening rounded to the nearest
  class, within a factor SOFT_SPACING^(1/2) of its H);
- artificial viscosity: GADGET-4's only form, the signal-velocity viscosity of
  Monaghan (1997) with alpha = ``ArtBulkViscConst`` = ``sph.av_alpha``;
  ``NO_SHEAR_VISCOSITY_LIMITER`` switches off its Balsara factor, as sphgrid
  has none;
- box: non-periodic, ``BoxSize`` = the exported box, so that the snapshot
  headers state it and the importer puts the origin at the box centre.
"""

from __future__ import annotations

from cases.spec import CaseSpec

#: Ratio between GADGET-4's adaptive gas-softening classes (64 of them: 2 h_min to
#: 2 h_min x 1.08^63 = 127 x 2 h_min).
SOFT_SPACING = 1.08
#: GADGET-4's tolerance on the neighbour number (its ``MaxNumNgbDeviation``).
MAX_NGB_DEVIATION = 0.1
#: Plummer-equivalent softening over the spline softening's support (GADGET).
SUPPORT_OVER_EPS = 2.8


def gadget4_parameters(spec: CaseSpec, t_end_tff: float, name: str, box: float,
                       h_mean: float) -> str:
    """The text of the GADGET-4 parameter file (times in s, lengths in cm).

    Parameters
    ----------
    spec : CaseSpec
        The exported case.
    t_end_tff : float
        End time [t_ff].
    name : str
        Run name: the initial conditions are ``{name}_ic.hdf5``.
    box : float
        Side of the exported box [cm] (the particles lie in [0, box]^3).
    h_mean : float
        Mean initial sphgrid h [cm] (sets the floor of the softening classes when
        the case has no ``sph.h_min``).
    """
    s = spec.sph
    t_ff = spec.time.t_ff_quoted
    t_end = t_end_tff * t_ff
    dt_snap = spec.output.snapshot_every * t_ff
    h_floor = s.h_min if s.h_min > 0 else 0.1 * h_mean
    eps_min = 2.0 * h_floor / SUPPORT_OVER_EPS
    eta = s.force_factor**2 * SUPPORT_OVER_EPS / 4.0
    from cases.units import G

    rows = [
        ("InitCondFile", f"{name}_ic", "ICFormat 3 appends .hdf5"),
        ("OutputDir", "output", ""), ("SnapshotFileBase", "snapshot", ""),
        ("OutputListFilename", "empty.txt", ""), ("OutputListOn", 0, ""),
        ("ICFormat", 3, "HDF5"), ("SnapFormat", 3, "HDF5"),
        ("NumFilesPerSnapshot", 1, ""), ("MaxFilesWithConcurrentIO", 1, ""),
        ("TimeLimitCPU", 86400, "s"), ("CpuTimeBetRestartFile", 86400, "s"),
        ("MaxMemSize", 1500, "MB per MPI task"),
        ("TimeBegin", 0.0, "s"), ("TimeMax", t_end, f"s = {t_end_tff} t_ff"),
        ("ComovingIntegrationOn", 0, ""), ("Omega0", 0, ""), ("OmegaLambda", 0, ""),
        ("OmegaBaryon", 0, ""), ("HubbleParam", 1.0, ""), ("Hubble", 0, ""),
        ("BoxSize", box, "cm, non-periodic build: only stated in the headers"),
        ("TimeOfFirstSnapshot", 0.0, "s"),
        ("TimeBetSnapshot", dt_snap, f"s = {spec.output.snapshot_every} t_ff"),
        ("TimeBetStatistics", dt_snap, "s"),
        ("ErrTolIntAccuracy", eta, "sqrt(2 eta eps/|a|) = force_factor sqrt(h/|a|)"),
        ("CourantFac", s.courant / 2.0, "2 C H / v_sig = sph.courant h / c_s at rest"),
        ("MaxSizeTimestep", 0.01 * t_ff, "s = 0.01 t_ff"), ("MinSizeTimestep", 0.0, ""),
        ("TypeOfOpeningCriterion", 0, "Barnes-Hut"), ("ErrTolTheta", s.theta, ""),
        ("ErrTolThetaMax", 1.0, "unused by the Barnes-Hut criterion"),
        ("ErrTolForceAcc", 0.005, "unused by the Barnes-Hut criterion"),
        ("TopNodeFactor", 2.5, ""), ("ActivePartFracForNewDomainDecomp", 0.01, ""),
        ("DesNumNgb", s.n_neigh, "(4 pi/3) H^3 rho = DesNumNgb m"),
        ("MaxNumNgbDeviation", MAX_NGB_DEVIATION, ""),
        ("UnitLength_in_cm", 1.0, ""), ("UnitMass_in_g", 1.0, ""),
        ("UnitVelocity_in_cm_per_s", 1.0, ""),
        ("GravityConstantInternal", G, "sphgrid's G (cgs)"),
        ("ArtBulkViscConst", s.av_alpha, "alpha of the signal-velocity viscosity"),
        ("MinEgySpec", 0, ""), ("InitGasTemp", 0, "0: u of the initial conditions"),
        ("MinimumComovingHydroSoftening", eps_min,
         f"cm: smallest gas softening support 2.8 eps = 2 h_min = {2 * h_floor:.3g} cm"),
        ("AdaptiveHydroSofteningSpacing", SOFT_SPACING, "ratio between the 64 classes"),
        ("GasSoftFactor", 1.0, "softening support = SPH support H"),
    ]
    for k in range(6):  # six softening classes, one per particle type (gas: class 0)
        rows += [(f"SofteningComovingClass{k}", eps_min, "cm (no particles but gas)"),
                 (f"SofteningMaxPhysClass{k}", eps_min, "cm"),
                 (f"SofteningClassOfPartType{k}", k, "")]
    lines = [f"% GADGET-4 parameter file for sphgrid case {spec.name} (cgs); the build's",
             "% Config.sh: SELFGRAVITY ISOTHERM_EQS ADAPTIVE_HYDRO_SOFTENING",
             "%   NO_SHEAR_VISCOSITY_LIMITER DOUBLEPRECISION=1 OUTPUT_IN_DOUBLEPRECISION",
             f"% run: mpirun -np 2 Gadget4 {name}.param   (an empty file empty.txt beside it)"]
    for tag, value, note in rows:
        v = repr(float(value)) if isinstance(value, float) else str(value)
        lines.append(f"{tag:<34} {v}" + (f"   % {note}" if note else ""))
    return "\n".join(lines) + "\n"
