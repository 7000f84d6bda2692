"""``CompactLBFGS``: torch's L-BFGS with the inverse-Hessian product in compact form.

``torch.optim.LBFGS`` applies the L-BFGS inverse Hessian with the two-loop recursion: four
small tensor operations per stored pair, run one by one from Python. With the GPLVM's long
history (100 pairs) that is ~1.2 ms per iteration, as much as an NLL evaluation at
N = 256. The compact representation (Byrd, Nocedal & Schnabel 1994, eq. 3.13) gives the
same product from the stored pairs as matrices:

    H g = gamma g + S^T p - gamma Y^T u,    u = R^-1 (S g),
    p = R^-T ((D + gamma Y Y^T) u - gamma (Y g))

with ``S, Y (m, n)`` the last ``m`` steps and gradient changes (oldest first),
``R = triu(S Y^T)``, ``D = diag(S Y^T)`` and ``gamma = s^T y / y^T y`` of the newest pair:
a dozen operations whatever ``m`` is. ``S Y^T`` and ``Y Y^T`` are updated by one row and
column per new pair. Everything else (arguments, the strong-Wolfe line search, the stopping
rules, which pairs are stored) is torch's, so the iterates agree with ``torch.optim.LBFGS``
up to rounding (checked in the tests).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import torch
from torch.optim.lbfgs import _strong_wolfe  # torch's line search, reused unchanged

__all__ = ["CompactLBFGS"]


class CompactLBFGS(torch.optim.LBFGS):
    """Full-batch L-BFGS; the arguments and stopping rules of ``torch.optim.LBFGS``.

    Args:
        params: the parameters (one group).
        lr: step length (the line search's initial step).
        max_iter: iterations per ``step``.
        max_eval: closure calls per ``step`` (default ``max_iter * 5 // 4``).
        tolerance_grad: stop when the largest gradient entry is below this.
        tolerance_change: stop when the step or the loss change is below this.
        history_size: stored curvature pairs.
        line_search_fn: ``"strong_wolfe"`` or ``None`` (fixed step ``lr``).
    """

    _scale: torch.Tensor | None = None  # (n,) per-entry scales of the flat parameters

    def scale_parameters(self, scales: Mapping[torch.Tensor, float]) -> None:
        """Optimise ``p / scale`` instead of ``p`` for the given parameters (others: 1).

        A diagonal preconditioner: in the scaled variables the gradient of ``p`` grows by
        ``scale`` and its steps by ``scale^2`` relative to the rest.
        ``GPLVMLitModule(hyperparameter_scale=...)`` scales the kernel hyperparameters this
        way, so that three of them keep pace with hundreds of latent coordinates.

        Raises:
            ValueError: a key is not one of the optimizer's parameters, or a scale is not a
                positive finite number.
        """
        by_id = {id(p): float(v) for p, v in scales.items()}
        known = {id(p) for p in self._params}
        if not set(by_id) <= known:
            raise ValueError("scale_parameters got tensors that are not this optimizer's params")
        bad = [v for v in by_id.values() if not (math.isfinite(v) and v > 0)]
        if bad:
            raise ValueError(f"parameter scales must be positive and finite, got {bad}")
        pieces = [torch.full((p.numel(),), by_id.get(id(p), 1.0), dtype=p.dtype, device=p.device)
                  for p in self._params]
        scale = torch.cat(pieces)
        self._scale = None if bool((scale == 1.0).all()) else scale

    @staticmethod
    def _store_pair(state: dict, s: torch.Tensor, y: torch.Tensor, history: int) -> None:
        """Append ``(s, y)`` to the history, dropping the oldest pair when it is full.

        The pairs live in buffers of twice the history, oldest first from ``first``: a full
        history advances ``first`` and is moved back to the front only once every
        ``history`` pairs, so storing a pair costs three matrix-vector products.
        """
        if "S" not in state:
            n, capacity = s.numel(), 2 * history
            state.update(S=s.new_zeros(capacity, n), Y=s.new_zeros(capacity, n),
                         SY=s.new_zeros(capacity, capacity), YY=s.new_zeros(capacity, capacity),
                         first=0, num_pairs=0)
        S, Y, SY, YY = state["S"], state["Y"], state["SY"], state["YY"]
        first, m = state["first"], state["num_pairs"]
        if m == history:
            first, m = first + 1, m - 1
        if first + m == len(S):  # out of room: move the m newest pairs to the front
            for buffer in (S, Y):
                buffer[:m] = buffer[first:first + m].clone()
            for buffer in (SY, YY):
                buffer[:m, :m] = buffer[first:first + m, first:first + m].clone()
            first = 0
        end = first + m
        S[end], Y[end] = s, y
        SY[end, first:end + 1] = Y[first:end + 1] @ s  # s_new . y_j
        SY[first:end, end] = S[first:end] @ y  # s_i . y_new
        YY[end, first:end + 1] = YY[first:end + 1, end] = Y[first:end + 1] @ y
        state["first"], state["num_pairs"] = first, m + 1

    @staticmethod
    def _inverse_hessian_times(state: dict, g: torch.Tensor, gamma: float) -> torch.Tensor:
        """``H g`` in compact form (module docstring)."""
        pairs = slice(state["first"], state["first"] + state["num_pairs"])
        S, Y = state["S"][pairs], state["Y"][pairs]
        SY, YY = state["SY"][pairs, pairs], state["YY"][pairs, pairs]
        R = SY.triu()
        u = torch.linalg.solve_triangular(R, (S @ g)[:, None], upper=True)
        rhs = (SY.diagonal()[:, None] * u).addmm_(YY, u, alpha=gamma)
        rhs.sub_((Y @ g)[:, None], alpha=gamma)
        p = torch.linalg.solve_triangular(R.T, rhs, upper=False)
        return (g * gamma).addmv_(S.T, p[:, 0]).addmv_(Y.T, u[:, 0], alpha=-gamma)

    @torch.no_grad()
    def step(self, closure):  # type: ignore[override]
        """Up to ``max_iter`` L-BFGS iterations; returns the loss at the starting point."""
        closure = torch.enable_grad()(closure)
        group = self.param_groups[0]
        lr = float(group["lr"])
        max_iter, max_eval = group["max_iter"], group["max_eval"]
        tolerance_grad, tolerance_change = group["tolerance_grad"], group["tolerance_change"]
        line_search_fn, history = group["line_search_fn"], group["history_size"]
        if line_search_fn not in (None, "strong_wolfe"):
            raise ValueError(
                f"line_search_fn must be None or 'strong_wolfe', got {line_search_fn!r}"
            )

        state = self.state[self._params[0]]
        state.setdefault("func_evals", 0)
        state.setdefault("n_iter", 0)
        orig_loss = closure()
        loss = float(orig_loss)
        current_evals = 1
        state["func_evals"] += 1
        flat_grad = self._gather_flat_grad()
        if flat_grad.abs().max() <= tolerance_grad:
            return orig_loss

        scale = self._scale
        d, t = state.get("d"), state.get("t")
        d_scaled = state.get("d_scaled", d)  # the direction in the scaled variables
        gamma = state.get("gamma", 1.0)
        prev_flat_grad = state.get("prev_flat_grad")
        n_iter = 0
        while n_iter < max_iter:
            n_iter += 1
            state["n_iter"] += 1
            g_scaled = flat_grad if scale is None else flat_grad * scale
            if state["n_iter"] == 1:
                d_scaled = g_scaled.neg()
                state.update(first=0, num_pairs=0)
                gamma = 1.0
            else:
                y = flat_grad.sub(prev_flat_grad)
                if scale is not None:
                    y.mul_(scale)
                s = d_scaled.mul(t)
                ys = float(y.dot(s))
                if ys > 1e-10:  # torch's curvature condition for storing a pair
                    self._store_pair(state, s, y, history)
                    gamma = ys / float(y.dot(y))
                if state.get("num_pairs", 0):
                    d_scaled = self._inverse_hessian_times(state, g_scaled, gamma).neg_()
                else:
                    d_scaled = g_scaled.mul(-gamma)
            d = d_scaled if scale is None else d_scaled * scale
            if prev_flat_grad is None:
                prev_flat_grad = flat_grad.clone(memory_format=torch.contiguous_format)
            else:
                prev_flat_grad.copy_(flat_grad)
            prev_loss = loss

            t = min(1.0, 1.0 / float(g_scaled.abs().sum())) * lr if state["n_iter"] == 1 else lr
            gtd = float(flat_grad.dot(d))
            if gtd > -tolerance_change:  # not a descent direction (any more)
                break
            if line_search_fn == "strong_wolfe":
                x_init = self._clone_param()

                def obj_func(x, step, direction):
                    return self._directional_evaluate(closure, x, step, direction)

                loss, flat_grad, t, ls_func_evals = _strong_wolfe(
                    obj_func, x_init, t, d, loss, flat_grad, gtd, max_ls=max_eval - current_evals
                )
                self._add_grad(t, d)
            else:
                self._add_grad(t, d)
                ls_func_evals = 0
                if n_iter != max_iter:
                    with torch.enable_grad():
                        loss = float(closure().detach())
                    flat_grad = self._gather_flat_grad()
                    ls_func_evals = 1
            current_evals += ls_func_evals
            state["func_evals"] += ls_func_evals

            if (n_iter == max_iter or current_evals >= max_eval
                    or flat_grad.abs().max() <= tolerance_grad
                    or d.mul(t).abs().max() <= tolerance_change
                    or abs(loss - prev_loss) < tolerance_change):
                break

        state.update(d=d, d_scaled=d_scaled, t=t, gamma=gamma, prev_flat_grad=prev_flat_grad,
                     prev_loss=prev_loss)
        return orig_loss
