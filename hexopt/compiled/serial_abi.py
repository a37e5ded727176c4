"""What ``codegen/`` writes into ``build/<model>/`` for a ``serial-3dof`` model, and
:mod:`hexopt.compiled.serial_runtime` reads back: the 3-DOF levelling NLP's level phase.

The names of the generated file and functions, the library and program, the entry points'
array lengths and status codes. ``codegen/c/hexopt_serial.h`` states the same numbers as
``HEXOPT_SERIAL_*`` macros; a test parses that header and compares. The vectors p and x are
:mod:`hexopt.levelling.serial_problem`'s (``P_*``, ``X_*``). Constants only: no CasADi, no
NumPy, so the onboard runtime can import it.
"""

from __future__ import annotations

#: The manifest's ``problem`` key of a 3-DOF build (a 2-DOF build has none).
PROBLEM = "serial-3dof"
N_P, N_X = 31, 24
#: The generated SQP's decision vector x_r = (t (3), s): the level phase with the joints
#: eliminated (hexopt.levelling.serial_nlp.reduced_level_nlp); the entry points take and give
#: the full N_X.
N_XR = 4

#: Base name of the generated C file and header (``serial_gen.c``, ``serial_gen.h``).
GENERATED_BASENAME = "serial_gen"
#: The generated CasADi functions, by role.
SOLVER = "serial_solver"            # nlpsol sqpmethod + qrqp, the level phase
CLOSED_FORM = "serial_closed_form"  # p -> (x0, violation): the six legs' closed-form IK
BOUNDS = "serial_bounds"            # () -> (lbx, ubx, lbg, ubg) of the level phase
KKT = "serial_kkt"                  # (x, p, lam_x, lam_g) -> (pr_inf, du_inf, comp_inf)
TOLERANCES = "serial_tolerances"    # () -> TOLERANCE_FIELDS
EXPAND = "serial_expand"            # (x_r, p) -> x: the full decision vector of a reduced one
FUNCTIONS = (SOLVER, CLOSED_FORM, BOUNDS, KKT, TOLERANCES, EXPAND)
#: Outputs of ``serial_tolerances``: the closed form's feasibility slack (m or rad) and the
#: C wrapper's acceptance tolerances of the SQP's answer.
TOLERANCE_FIELDS = ("feasible_tol", "acc_pr", "acc_du", "acc_comp")

LIBRARY_NAME = "libserial_levelling.so"
PROGRAM_NAME = "serial_cli"

#: Entries of the ``info`` array ``hexopt_serial_level`` fills: the KKT residuals of the
#: answer (NaN when the SQP did not run) and the closed form's violation.
INFO_FIELDS = ("pr_inf", "du_inf", "comp_inf", "closed_form_violation")
N_INFO = len(INFO_FIELDS)

#: Return codes of ``hexopt_serial_level`` and ``hexopt_serial_closed_form``
#: (codegen/c/hexopt_serial.h). Anything but OK: not levelled by the C; the caller runs the
#: most-level phase (Python, IPOPT) or reports the failure.
OK = 0              # levelled: the SQP's answer is a KKT point within the acceptance tolerances
ERR_ARG = -1        # NULL pointer or workspace too small
ERR_SOLVER = -2     # a generated function returned non-zero
ERR_NONFINITE = -3  # NaN or Inf in the answer
ERR_KKT = -4        # the SQP's answer is not a KKT point within the acceptance tolerances
ERR_MEM = -5        # no free solver memory slot
NOT_STARTED = -7    # the closed form leaves the joint limits or a foot's reach: no level start
STATUS = {OK: "Levelled", ERR_ARG: "Invalid_Argument", ERR_SOLVER: "Solver_Returned_Error",
          ERR_NONFINITE: "Non_Finite_Solution", ERR_KKT: "KKT_Check_Failed",
          ERR_MEM: "No_Solver_Memory", NOT_STARTED: "Closed_Form_Outside_Limits"}
