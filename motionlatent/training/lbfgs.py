"""``CompactLBFGS``: torch's L-BFGS with the inverse-Hessian product in compact (or dense) form.

``torch.optim.LBFGS`` applies the L-BFGS inverse Hessian with the two-loop recursion: four
small tensor operations per stored pair, run one by one from Python, about 1.2 ms per
iteration with 100 pairs (as much as an NLL evaluation at N = 256) and proportionally more
with the GPLVM's 600. The compact representation (Byrd, Nocedal & Schnabel 1994, eq. 3.13)
gives the same product from the stored pairs as matrices:

    H g = gamma g + S^T p - gamma Y^T u,    u = R^-1 (S g),
    p = R^-T ((D + gamma Y Y^T) u - gamma (Y g))

with ``S, Y (m, n)`` the last ``m`` steps and gradient changes (oldest first),
``R = triu(S Y^T)``, ``D = diag(S Y^T)`` and ``gamma = s^T y / y^T y`` of the newest pair:
a dozen operations whatever ``m`` is (``_inverse_hessian_times`` keeps ``R^-1``, ``Y Y^T``
and ``D`` up to date one pair at a time). Per iteration it reads about ``4 m n + 3 m^2``
numbers (the pairs and ``R^-1`` twice, ``Y Y^T`` once).

Dense forms (``inverse_hessian=``). When ``n`` is not much larger than ``m`` the same
product is cheaper from ``n x n`` matrices. With ``V = I - rho y s^T``, ``rho = 1 / s^T y``,
L-BFGS's ``H_k`` (started from ``gamma_k I`` afresh at every iteration) is

    H_k = gamma_k A_k + B_k,   A_k = V_k^T A_{k-1} V_k,   B_k = V_k^T B_{k-1} V_k + rho_k s_k s_k^T

from ``A_0 = I``, ``B_0 = 0``. ``"dense"`` keeps ``A`` and ``B`` (4 n^2 numbers read per
iteration: one pass for ``X y`` and ``X g``, one rank-two update in place), which gives
torch's iterates up to rounding while at most ``history_size`` pairs are stored; a matrix
cannot forget a pair, so past that it is L-BFGS with every pair kept. ``"bfgs"`` is dense
BFGS (Nocedal & Wright eq. 6.17, ``H_0 = (s^T y / y^T y) I`` from the first pair, eq. 6.20):
one matrix, 2 n^2 numbers. Measured (``scripts/benchmarks/NOTES.md``, one thread, 600
pairs): one direction costs 1.6 ms dense against 3.4 ms compact at n = 515, level at
n = 900. On the exact GPLVM at N = 256 (515 parameters) ``"dense"`` cut the fit's CPU by
8 % (the evaluations dominate), short of the 10 % asked, and on an unconverged seed ended
higher; ``"bfgs"`` needed 1.6-1.8x the evaluations. So ``"compact"`` is the default. On
the coarse levels of ``fit_gplvm(coarse_stride=...)`` the dense form won (fewer evaluations
and less CPU), so they use ``"auto"`` (``training.fit.COARSE_OPTIMIZER``), which goes dense
only up to the largest size where a fit measured that win
(``DENSE_MAX_PARAMETERS_PER_PAIR``).

The iterates live in one flat vector; a closure call copies a trial point into the
parameters first. A step whose parameters are untouched since the previous step ended
starts from that step's last evaluation, made at exactly this point, instead of calling
the closure again (one evaluation in 21 at 20 iterations per step). Everything else
(arguments, the strong-Wolfe line search, the stopping rules, which pairs are stored) is
torch's, so the iterates agree with ``torch.optim.LBFGS`` up to rounding (checked in the
tests).

Host synchronisation is inherent here: the curvature test, the descent test, the
strong-Wolfe conditions and the stopping rules compare scalars on the host. Scalars that
are ready together are read in one ``devices.read_back`` (s^T y with y^T y; the two terms
of the new ``R^-1`` column; the gradient and step norms of the stopping test), which leaves
about 8 host reads per iteration at 20 iterations per step (a fresh step: ~11), one of
them per closure call (``tests/training/test_host_syncs.py`` measures and bounds it).
Against a GPU evaluation of a few milliseconds each costs some microseconds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import torch
from torch.optim.lbfgs import _strong_wolfe  # torch's line search, reused unchanged

from motionlatent import devices

__all__ = ["CompactLBFGS", "DENSE_MAX_PARAMETERS_PER_PAIR", "INVERSE_HESSIAN_FORMS"]

#: ``CompactLBFGS(inverse_hessian=...)``: the forms of the inverse-Hessian product.
INVERSE_HESSIAN_FORMS = ("auto", "compact", "dense", "bfgs")
#: ``inverse_hessian="auto"`` keeps the product dense up to this many parameters per
#: history pair: the largest size at which a whole fit measured the dense form's win (the
#: stride-50 level of the ``coarse_to_fine`` benchmark: 603 parameters, 600 pairs). One
#: direction alone is cheaper dense up to 1.5 per pair (level at n = 900 with 600 pairs),
#: but no fit between was measured (rule and figures: ``scripts/benchmarks/NOTES.md``).
DENSE_MAX_PARAMETERS_PER_PAIR = 1.005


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
        inverse_hessian: how the inverse-Hessian product is formed (module docstring):
            ``"compact"`` (default: L-BFGS, the newest ``history_size`` pairs),
            ``"dense"`` (the same product kept as two ``n x n`` matrices: torch's iterates
            while at most ``history_size`` pairs are stored, every pair kept after that),
            ``"bfgs"`` (dense BFGS) or ``"auto"``: ``"dense"`` when the ``n`` flat
            parameters number at most ``DENSE_MAX_PARAMETERS_PER_PAIR * history_size``
            (the sizes where a fit measured its win), else ``"compact"``. The form is fixed
            at the first iteration of a fresh history and saved in the state, so a loaded
            state continues in its own form whatever this argument says.
    """

    def __init__(self, params, lr: float = 1, max_iter: int = 20, max_eval: int | None = None,
                 tolerance_grad: float = 1e-7, tolerance_change: float = 1e-9,
                 history_size: int = 100, line_search_fn: str | None = None,
                 inverse_hessian: str = "compact") -> None:
        if inverse_hessian not in INVERSE_HESSIAN_FORMS:
            raise ValueError(f"inverse_hessian must be one of {INVERSE_HESSIAN_FORMS}, "
                             f"got {inverse_hessian!r}")
        super().__init__(params, lr=lr, max_iter=max_iter, max_eval=max_eval,
                         tolerance_grad=tolerance_grad, tolerance_change=tolerance_change,
                         history_size=history_size, line_search_fn=line_search_fn)
        self.inverse_hessian = inverse_hessian

    def _form(self, num_parameters: int, history: int) -> str:
        """The product's form for a fresh history (``"auto"`` resolved by size)."""
        if self.inverse_hessian != "auto":
            return self.inverse_hessian
        # Rounded: 1.005 * 600 is 602.99999999999989 in binary.
        dense = num_parameters <= round(DENSE_MAX_PARAMETERS_PER_PAIR * history, 6)
        return "dense" if dense else "compact"

    _scale: torch.Tensor | None = None  # (n,) per-entry scales of the flat parameters
    # (parameter versions, loss, flat gradient, flat parameters) where the last step ended;
    # not in the state dict: a loaded optimizer evaluates its first point afresh.
    _last_evaluation: tuple | None = None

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
    def _inverse_hessian_times(
        state: dict,
        g: torch.Tensor,
        gamma: float,
        history: int,
        pair: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """``H g`` in compact form (module docstring), after appending ``pair = (s, y)``.

        The pairs are the rows of one buffer, interleaved (``s_0, y_0, s_1, y_1, ...``),
        oldest first from pair ``first``; a full history drops its oldest pair. ``R^-1`` is
        kept instead of ``R``: appending a column to a triangular matrix appends one to its
        inverse, and dropping the oldest pair leaves the trailing block, the inverse of
        ``R``'s trailing block. Every product is then a matrix-vector product on slices of
        the buffers (triangular solves would copy the slices first: 0.5 ms each at 600
        pairs), and the work is memory-bound, so the new pair's products share their passes
        with those of ``g``: one pass over the pairs gives ``S y``, ``Y y``, ``S g`` and
        ``Y g``, one over ``R^-1`` its new column and ``R^-1 S g``. The buffers grow on
        demand up to a quarter more than the history; a full history is moved back to the
        front once every ``history // 4`` pairs.
        """
        if pair is None:
            live = slice(state["first"], state["first"] + state["num_pairs"])
            pairs = state["pairs"][2 * live.start:2 * live.stop]
            R_inv = state["R_inv"][live, live]
            Pg = pairs @ g  # s_i . g and y_i . g, interleaved
            Sg, Yg = Pg[0::2], Pg[1::2]
            u = R_inv @ Sg
        else:
            s, y = pair
            if "pairs" not in state:
                state.update(pairs=s.new_empty(0, s.numel()), R_inv=s.new_empty(0, 0),
                             YY=s.new_empty(0, 0), D=s.new_empty(0), first=0, num_pairs=0)
            first, m = state["first"], state["num_pairs"]
            if m == history:
                first, m = first + 1, m - 1
            if first + m == len(state["D"]):  # no room after the newest pair
                CompactLBFGS._move_to_front(state, first, m, history + max(history // 4, 1))
                first = 0
            end = first + m
            live = slice(first, end + 1)
            pairs, R_inv, YY = state["pairs"], state["R_inv"], state["YY"]
            pairs[2 * end], pairs[2 * end + 1] = s, y
            pairs = pairs[2 * first:2 * end + 2]
            # (y, g) . (s_i, y_i). The products with two vectors are written as (2, n) x
            # (n, m): torch's (MKL's) (m, n) x (n, 2) took 2.5 times as long (1.2 against
            # 0.49 ms at 1200 x 515, 46 against 28 ms at 1200 x 20,203; one thread).
            products = torch.stack((y, g)) @ pairs.T
            YY[end, live] = YY[live, end] = products[0, 1::2]
            # One host read for both scalars: s^T y and the newest s_i . g.
            sy, sg_newest = devices.read_back([products[0, -2], products[1, -2]])
            state["D"][end] = sy
            Sg, Yg = products[1, 0::2], products[1, 1::2]
            # [[R, c], [0, sy]]^-1 = [[R^-1, w], [0, 1 / sy]],  w = -R^-1 c / sy
            old = torch.stack((products[0, 0:-2:2], Sg[:-1])) @ R_inv[first:end, first:end].T
            w = old[0].div_(-sy)
            R_inv[first:end, end] = w
            R_inv[end, first:end] = 0.0
            R_inv[end, end] = 1.0 / sy
            R_inv = R_inv[live, live]
            u = torch.cat((old[1].add_(w, alpha=sg_newest), Sg[-1:] / sy))
            state["first"], state["num_pairs"] = first, m + 1
        YY, D = state["YY"][live, live], state["D"][live]
        rhs = (D * u).addmv_(YY, u, alpha=gamma).sub_(Yg, alpha=gamma)
        p = R_inv.T @ rhs
        coefficients = torch.stack((p, u.mul_(-gamma)), dim=1).reshape(-1)  # p_i, -gamma u_i
        return torch.addmv(g, pairs.T, coefficients, beta=gamma)

    @staticmethod
    def _dense_inverse_hessian_times(
        state: dict,
        g: torch.Tensor,
        gamma: float,
        form: str,
        pair: tuple[torch.Tensor, torch.Tensor, float] | None = None,
    ) -> torch.Tensor:
        """``H g`` from dense matrices (module docstring), after absorbing ``pair = (s, y, s^T y)``.

        ``state["dense"] (k, n, n)`` holds ``[A, B]`` (``form="dense"``, ``H = gamma A + B``)
        or ``[H]`` (``"bfgs"``, started at ``gamma I`` from the first pair). A pair updates
        each matrix ``X`` to ``V^T X V (+ rho s s^T for B and H)``, ``V = I - rho y s^T``,
        ``rho = 1 / s^T y``: with ``x = X y`` that is the symmetric rank-two update
        ``X + s w^T + w s^T``, ``w = (c / 2) s - rho x``, ``c = rho^2 y^T x (+ rho)``. One
        pass over the matrices gives ``X y`` and ``X g`` (the new product follows from
        them), one more updates them in place.
        """
        if pair is None:
            X = state["dense"]
            k, n, _ = X.shape
            products = (X.view(k * n, n) @ g).view(k, n)
        else:
            s, y, sy = pair
            n = s.numel()
            if state.get("dense") is None:
                if form == "dense":  # A_0 = I, B_0 = 0
                    X = s.new_zeros(2, n, n)
                    X[0].diagonal().fill_(1.0)
                else:  # Nocedal & Wright (6.20): H_0 = (s^T y / y^T y) I
                    X = s.new_zeros(1, n, n)
                    X[0].diagonal().fill_(gamma)
                state["dense"] = X
            X = state["dense"]
            k = X.shape[0]
            rho = 1.0 / sy
            # Two matrix-vector products, not one product with (y, g) as columns: torch's
            # (MKL's) (k n, n) x (n, 2) product took twice as long as two (0.93 ms against
            # 0.49 at n = 515, k = 2).
            flat = X.view(k * n, n)
            Xy, Xg = (flat @ y).view(k, n), (flat @ g).view(k, n)
            yXy, yXg = Xy @ y, Xy @ g  # (k,) each; y^T X g = (X y)^T g: X is symmetric
            c = yXy.mul_(rho * rho)
            c[-1] += rho  # the rho s s^T term: B's, or H's
            sg = s.dot(g)
            # V^T X V g = X g - rho (s^T g) X y + (c s^T g - rho y^T X g) s
            products = Xg.addcmul_(Xy, sg.mul(-rho)).addcmul_(
                (c * sg).sub_(yXg, alpha=rho).unsqueeze(1), s)
            w = torch.addcmul(Xy.mul(-rho), c.mul_(0.5).unsqueeze(1), s)  # (k, n)
            s_k = s.expand(k, n)
            X.baddbmm_(torch.stack((s_k, w), dim=2), torch.stack((w, s_k), dim=1))
            state["num_pairs"] = state.get("num_pairs", 0) + 1
        if k == 1:
            return products[0]
        return products[1].add_(products[0], alpha=gamma)

    @staticmethod
    def _live_copies(state: dict, first: int, m: int) -> dict[str, torch.Tensor]:
        """Copies of the buffers' entries for the ``m`` pairs from ``first`` on."""
        live = slice(first, first + m)
        return {
            "pairs": state["pairs"][2 * first:2 * (first + m)].clone(),
            "R_inv": state["R_inv"][live, live].clone(),
            "YY": state["YY"][live, live].clone(),
            "D": state["D"][live].clone(),
        }

    @staticmethod
    def _move_to_front(state: dict, first: int, m: int, max_capacity: int) -> None:
        """Move the ``m`` live pairs to the front, growing the buffers while below full size."""
        live = CompactLBFGS._live_copies(state, first, m)
        capacity = len(state["D"])
        if capacity < max_capacity:  # grow (doubling); at full size, only move
            capacity = min(max(2 * capacity, 8), max_capacity)
            state["pairs"] = state["pairs"].new_empty(2 * capacity, state["pairs"].shape[1])
            state["R_inv"] = state["R_inv"].new_empty(capacity, capacity)
            state["YY"] = state["YY"].new_empty(capacity, capacity)
            state["D"] = state["D"].new_empty(capacity)
        state["pairs"][:2 * m] = live["pairs"]
        state["R_inv"][:m, :m] = live["R_inv"]
        state["YY"][:m, :m] = live["YY"]
        state["D"][:m] = live["D"]

    def state_dict(self) -> dict:
        """torch's state dict, with only the live curvature pairs (no spare buffer rows)."""
        state_dict = super().state_dict()
        for key, param_state in state_dict["state"].items():
            if "pairs" in param_state:
                live = self._live_copies(param_state, param_state["first"],
                                         param_state["num_pairs"])
                # A new dict: the optimizer's own state is left alone.
                state_dict["state"][key] = {**param_state, **live, "first": 0}
        return state_dict

    def load_state_dict(self, state_dict: dict) -> None:
        """torch's ``load_state_dict``, keeping the saved form's name a string.

        torch casts a state's values by type and rebuilds any iterable, a string included,
        as a generator; the form (``"compact"``, ``"dense"``, ``"bfgs"``) is put back.
        """
        super().load_state_dict(state_dict)
        for key, saved in state_dict["state"].items():
            if "inverse_hessian" in saved:
                self.state[self._params[key]]["inverse_hessian"] = saved["inverse_hessian"]

    def _versions(self) -> tuple[tuple[int, int], ...]:
        """Identity and in-place version of every parameter: equal means untouched."""
        return tuple((p.data_ptr(), p._version) for p in self._params)

    @torch.no_grad()
    def step(self, closure):  # type: ignore[override]
        """Up to ``max_iter`` L-BFGS iterations; returns the loss at the starting point.

        The iterates live in one flat vector ``x``; a closure call first copies a trial point
        into the parameters (one ``_foreach_copy_``). When the parameters are untouched since
        the previous step ended, its last evaluation (made at exactly this point) starts the
        step instead of a fresh closure call, so a step of ``k`` iterations usually costs
        ``k`` evaluations, not ``k + 1``. Like ``torch.optim.LBFGS``, the closure must compute
        the same function at every step.
        """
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
        params = self._params
        if any(p.is_complex() for p in params):
            raise ValueError("CompactLBFGS optimises real parameters only")
        numels = [p.numel() for p in params]

        def move_to(x: torch.Tensor) -> None:
            """Copy the flat ``x`` into the parameters."""
            torch._foreach_copy_(params, [v.view_as(p) for v, p in zip(x.split(numels), params)])

        def evaluate(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            """Loss and flat gradient at ``x``, leaving the parameters at ``x``."""
            move_to(x)
            loss = closure()
            state["func_evals"] += 1
            return loss, self._gather_flat_grad()

        state = self.state[params[0]]
        state.setdefault("func_evals", 0)
        state.setdefault("n_iter", 0)
        last, self._last_evaluation = self._last_evaluation, None
        if last is not None and last[0] == self._versions():
            _, orig_loss, flat_grad, x = last
        else:
            orig_loss = closure()
            state["func_evals"] += 1
            flat_grad = self._gather_flat_grad()
            x = torch.cat([p.detach().reshape(-1) for p in params])
        loss, grad_max = devices.read_back([orig_loss, flat_grad.abs().max()])
        current_evals = 1  # as torch: the starting point counts against max_eval
        if grad_max <= tolerance_grad:
            self._last_evaluation = (self._versions(), orig_loss.detach(), flat_grad, x)
            return orig_loss

        scale = self._scale
        d, t = state.get("d"), state.get("t")
        d_scaled = state.get("d_scaled", d)  # the direction in the scaled variables
        gamma = state.get("gamma", 1.0)
        prev_flat_grad = state.get("prev_flat_grad")
        prev_loss = state.get("prev_loss")
        at_x = True  # loss and flat_grad are those of x
        last_loss: torch.Tensor | None = orig_loss  # the loss tensor at x, if there is one
        trial: dict = {}  # the last point the line search evaluated

        def obj_func(x: torch.Tensor, step: float, direction: torch.Tensor):
            trial.update(step=step, x=x.add(direction, alpha=step))
            trial_loss, trial_grad = evaluate(trial["x"])
            trial["loss"] = trial_loss
            return float(trial_loss), trial_grad

        n_iter = 0
        while n_iter < max_iter:
            n_iter += 1
            state["n_iter"] += 1
            g_scaled = flat_grad if scale is None else flat_grad * scale
            if state["n_iter"] == 1:
                d_scaled = g_scaled.neg()
                state.update(first=0, num_pairs=0, dense=None,
                             inverse_hessian=self._form(g_scaled.numel(), history))
                gamma = 1.0
            else:
                y = flat_grad.sub(prev_flat_grad)
                if scale is not None:
                    y.mul_(scale)
                s = d_scaled.mul(t)
                ys, yy = devices.read_back([y.dot(s), y.dot(y)])  # one host read
                pair = None
                if ys > 1e-10:  # torch's curvature condition for storing a pair
                    pair = (s, y)
                    gamma = ys / yy
                form = state.get("inverse_hessian", "compact")  # older states: compact
                if pair is None and not state.get("num_pairs", 0):
                    d_scaled = g_scaled.mul(-gamma)
                elif form == "compact":
                    d_scaled = self._inverse_hessian_times(
                        state, g_scaled, gamma, history, pair
                    ).neg_()
                else:
                    d_scaled = self._dense_inverse_hessian_times(
                        state, g_scaled, gamma, form, None if pair is None else (s, y, ys)
                    ).neg_()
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
                loss, flat_grad, t, ls_func_evals = _strong_wolfe(
                    obj_func, x, t, d, loss, flat_grad, gtd, max_ls=max_eval - current_evals
                )
                if trial["step"] == t:  # the parameters are already there
                    x, last_loss = trial["x"], trial["loss"]
                else:
                    x, last_loss = x.add(d, alpha=t), None
                    move_to(x)
            else:
                x = x.add(d, alpha=t)
                ls_func_evals = 0
                if n_iter != max_iter:
                    last_loss, flat_grad = evaluate(x)
                    loss = float(last_loss)
                    ls_func_evals = 1
                else:
                    move_to(x)
                    at_x = False  # loss and flat_grad are still those of the previous x
            current_evals += ls_func_evals

            if n_iter == max_iter or current_evals >= max_eval:
                break
            # torch's remaining stopping tests, from one host read.
            grad_max, step_max = devices.read_back([flat_grad.abs().max(),
                                                    d.mul(t).abs().max()])
            if (grad_max <= tolerance_grad or step_max <= tolerance_change
                    or abs(loss - prev_loss) < tolerance_change):
                break

        state.update(d=d, d_scaled=d_scaled, t=t, gamma=gamma, prev_flat_grad=prev_flat_grad,
                     prev_loss=prev_loss)
        if at_x:
            if last_loss is None:
                last_loss = torch.tensor(loss, dtype=flat_grad.dtype, device=flat_grad.device)
            self._last_evaluation = (self._versions(), last_loss.detach(), flat_grad, x)
        return orig_loss
