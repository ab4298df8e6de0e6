"""Simultaneous quadratic stabilization (SQS) of the linearizations A_i (paper, Sec. 3).

Find one W = W^T > 0 and one gamma > 0 such that, at every nominal point i (Eq. 4),

    A_i W + W A_i^T - gamma B B^T < 0,   B = [0; I].

Then tau_breve = (gamma/2) B^T W^-1 xi_err stabilizes every A_i with the common Lyapunov
function xi_err^T W^-1 xi_err. The construction (Eqs. 6-9), for the regular form
A_i = [[A11, A12], [A21_i, A22_i]] with A12 invertible and the designer's choices F (Hurwitz),
Q0 < 0, R > 0:

    F W1 + W1 F^T = Q0                   (Lyapunov equation; W1 > 0 since F is Hurwitz)
    A12 W2^T = (F - A11) W1              (makes the (1,1) block of Eq. 4 equal to Q0)
    W3 = W2^T W1^-1 W2 + R               (W > 0 by the Schur complement)

and with M_i = A_i W + W A_i^T = [[Q0, X_i], [X_i^T, Y_i]], Eq. 4 holds (Schur complement on
the negative definite Q0) iff gamma > gamma_i = lambda_max(Y_i - X_i^T Q0^-1 X_i) (Eq. 8).

The paper's choices A11 = 0, A12 = I, F = -I, Q0 = -2I, R = I give W1 = I, W2 = -I, W3 = 2I,
W = [[I, -I], [-I, 2I]], W^-1 = [[2I, I], [I, I]], B^T W^-1 = [I, I], and the closed form

    X_i = 2I + A21^T - A22^T,  Y_i = 2(A22 + A22^T) - (A21 + A21^T),
    gamma_i = lambda_max(Y_i + 1/2 X_i^T X_i).

Note the transpose on A22 in X_i: it is the (1,2) block of A W + W A^T, whose W A^T part
contributes (A21 - A22)^T. Without the transpose the formula differs whenever A22 is not
symmetric (the Coriolis terms make it so); `gamma_closed_form` is proved equal to the general
algorithm in the tests.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg

from ..errors import ConfigError

N = 6  # size of each block (eta and eta_dot)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _as_block(value, name: str) -> np.ndarray:
    """A scalar (times I6) or a 6 x 6 matrix."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"SQS design: '{name}' must be a scalar or a {N}x{N} matrix, got {value!r}") from None
    if a.ndim == 0:
        a = float(a) * np.eye(N)
    if a.shape != (N, N):
        raise ConfigError(f"SQS design: '{name}' must be a scalar or a {N}x{N} matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"SQS design: '{name}' must be finite")
    return a


def _symmetric(a: np.ndarray, name: str) -> None:
    if not np.allclose(a, a.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(a).max())):
        raise ConfigError(f"SQS design: '{name}' must be symmetric")


# The paper's choices of F, Q0 and R (each times I6): the defaults of ControllerConfig's.
PAPER_F, PAPER_Q0, PAPER_R = -1.0, -2.0, 1.0


@dataclasses.dataclass(frozen=True)
class SqsChoices:
    """The designer's choices of Eqs. 6-9: F, Q0, R (settings of `ControllerConfig`) and the
    regular form A11, A12 (default the paper's 0 and I).

    Each may be given as a scalar (times I6) or a 6 x 6 matrix; validated on construction
    (the one check of F, Q0 and R: the config builds its choices through this).
    """

    F: np.ndarray
    Q0: np.ndarray
    R: np.ndarray
    A11: np.ndarray = 0.0
    A12: np.ndarray = 1.0

    def __post_init__(self) -> None:
        for name in ("A11", "A12", "F", "Q0", "R"):
            object.__setattr__(self, name, _frozen(_as_block(getattr(self, name), name)))
        if abs(np.linalg.det(self.A12)) < 1e-12 or np.linalg.cond(self.A12) > 1e12:
            raise ConfigError("SQS design: 'A12' must be invertible (regular form)")
        if np.linalg.eigvals(self.F).real.max() >= 0.0:
            raise ConfigError(
                "SQS design: 'F' must be Hurwitz (every eigenvalue with negative real part), "
                f"largest real part {np.linalg.eigvals(self.F).real.max():.4g}"
            )
        _symmetric(self.Q0, "Q0")
        if np.linalg.eigvalsh(self.Q0).max() >= 0.0:
            raise ConfigError(
                "SQS design: 'Q0' must be negative definite, largest eigenvalue "
                f"{np.linalg.eigvalsh(self.Q0).max():.4g}"
            )
        _symmetric(self.R, "R")
        if np.linalg.eigvalsh(self.R).min() <= 0.0:
            raise ConfigError(
                "SQS design: 'R' must be positive definite, smallest eigenvalue "
                f"{np.linalg.eigvalsh(self.R).min():.4g}"
            )

    def is_paper_choice(self) -> bool:
        return all(np.array_equal(getattr(self, k), getattr(PAPER_CHOICES, k)) for k in ("A11", "A12", "F", "Q0", "R"))


PAPER_CHOICES = SqsChoices(F=PAPER_F, Q0=PAPER_Q0, R=PAPER_R)


def input_matrix() -> np.ndarray:
    """B = [0; I6]."""
    return np.vstack([np.zeros((N, N)), np.eye(N)])


def common_lyapunov_matrix(choices: SqsChoices = PAPER_CHOICES) -> np.ndarray:
    """W = [[W1, W2], [W2^T, W3]] of Eqs. 6-7 (12 x 12, symmetric positive definite)."""
    W1 = scipy.linalg.solve_continuous_lyapunov(choices.F, choices.Q0)  # F W1 + W1 F^T = Q0
    W1 = 0.5 * (W1 + W1.T)
    W2 = np.linalg.solve(choices.A12, (choices.F - choices.A11) @ W1).T
    W3 = W2.T @ np.linalg.solve(W1, W2) + choices.R
    W = np.block([[W1, W2], [W2.T, W3]])
    return 0.5 * (W + W.T)


def system_matrix(A21: np.ndarray, A22: np.ndarray, choices: SqsChoices = PAPER_CHOICES) -> np.ndarray:
    """A_i = [[A11, A12], [A21, A22]]."""
    return np.block([[choices.A11, choices.A12], [A21, A22]])


def gamma_general(
    A21: np.ndarray, A22: np.ndarray, choices: SqsChoices = PAPER_CHOICES, W: np.ndarray | None = None
) -> float:
    """gamma_i of Eq. 8 by the general construction (any valid `choices`)."""
    W = common_lyapunov_matrix(choices) if W is None else W
    A = system_matrix(A21, A22, choices)
    M = A @ W + W @ A.T
    Q0, X, Y = M[:N, :N], M[:N, N:], M[N:, N:]
    S = Y - X.T @ np.linalg.solve(Q0, X)
    return float(np.linalg.eigvalsh(0.5 * (S + S.T)).max())


def gamma_closed_form(A21: np.ndarray, A22: np.ndarray) -> float:
    """gamma_i = lambda_max(q2 + 1/2 q^T q) for the paper's choices (module docstring)."""
    I = np.eye(N)
    q = 2.0 * I + A21.T - A22.T
    q2 = 2.0 * (A22 + A22.T) - (A21 + A21.T)
    S = q2 + 0.5 * q.T @ q
    return float(np.linalg.eigvalsh(0.5 * (S + S.T)).max())


def stability_margin(
    A21: np.ndarray, A22: np.ndarray, W: np.ndarray, gamma: float, choices: SqsChoices = PAPER_CHOICES
) -> float:
    """lambda_max(A W + W A^T - gamma B B^T): negative iff Eq. 4 holds at this point."""
    A = system_matrix(A21, A22, choices)
    B = input_matrix()
    M = A @ W + W @ A.T - gamma * B @ B.T
    return float(np.linalg.eigvalsh(0.5 * (M + M.T)).max())


def choose_gamma(gamma_i: np.ndarray, margin: float) -> float:
    """gamma = margin * max_i gamma_i (margin > 1, ControllerConfig's gamma_margin, keeps Eq. 4
    strict).

    If every gamma_i <= 0 the linearizations are stable as they stand and any gamma > 0
    satisfies Eq. 4; we then return gamma = margin (so that feedback remains).
    """
    g = float(np.max(gamma_i))
    return margin * g if g > 0.0 else float(margin)
