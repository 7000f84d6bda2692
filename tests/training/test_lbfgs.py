"""``CompactLBFGS``: the compact inverse-Hessian product and torch's L-BFGS iterates."""

from __future__ import annotations

import io
import math

import pytest
import torch

from motionlatent.training import CompactLBFGS

F64 = torch.float64


def two_loop(S: list[torch.Tensor], Y: list[torch.Tensor], g: torch.Tensor) -> torch.Tensor:
    """H g by the textbook two-loop recursion (Nocedal & Wright, Algorithm 7.4)."""
    q, alphas = g.clone(), []
    for s, y in zip(reversed(S), reversed(Y)):
        alpha = s.dot(q) / y.dot(s)
        q -= alpha * y
        alphas.append(alpha)
    r = q * (S[-1].dot(Y[-1]) / Y[-1].dot(Y[-1]))
    for s, y, alpha in zip(S, Y, reversed(alphas)):
        r += s * (alpha - y.dot(r) / y.dot(s))
    return r


def _random_hessian(seed: int, n: int = 9) -> tuple[torch.Generator, torch.Tensor]:
    """A seeded generator and, drawn from it, a random SPD ``(n, n)`` Hessian ``A A^T + I``."""
    g = torch.Generator().manual_seed(seed)
    A = torch.randn(n, n, generator=g, dtype=F64)
    return g, A @ A.T + torch.eye(n, dtype=F64)


@pytest.mark.parametrize("history", [4, 7])
def test_compact_product_equals_two_loop_recursion(history: int) -> None:
    """Pairs pushed past the history (and past the buffer's room) keep the newest ones;
    a step that stores no pair multiplies with the pairs already there."""
    g, hessian = _random_hessian(seed=0)
    n = hessian.shape[0]
    state: dict = {}
    S, Y = [], []
    for step in range(3 * history + 2):
        gradient = torch.randn(n, generator=g, dtype=F64)
        if step % 3 == 2:  # no new pair (torch's curvature test rejected it)
            pair = None
        else:
            s = torch.randn(n, generator=g, dtype=F64)
            pair = (s, hessian @ s)  # curvature pairs of a quadratic: s^T y > 0
            S, Y = (S + [s])[-history:], (Y + [pair[1]])[-history:]
        gamma = float(S[-1].dot(Y[-1]) / Y[-1].dot(Y[-1]))
        compact = CompactLBFGS._inverse_hessian_times(state, gradient, gamma, history, pair)
        torch.testing.assert_close(compact, two_loop(S, Y, gradient), rtol=1e-10, atol=1e-12)


def _objective(x: torch.Tensor, seed: int) -> torch.Tensor:
    """A smooth, non-quadratic, well-conditioned objective in 12 variables."""
    g = torch.Generator().manual_seed(seed)
    A = torch.randn(30, 12, generator=g, dtype=F64)
    b = torch.randn(30, generator=g, dtype=F64)
    return torch.nn.functional.softplus(A @ x - b).sum() + 0.05 * x.pow(4).sum()


def _problem(seed: int = 1) -> tuple[torch.Tensor, callable]:
    x = torch.zeros(12, dtype=F64, requires_grad=True)
    return x, lambda: _objective(x, seed)


@pytest.mark.parametrize(("line_search_fn", "reused"), [("strong_wolfe", 5), (None, 0)])
def test_iterates_match_torch_lbfgs(line_search_fn: str | None, reused: int) -> None:
    """Same iterates; a step starts from the previous step's last evaluation when it was
    made at the final point (line search: 5 of 6 steps; fixed steps end unevaluated)."""
    paths, iterations, calls = [], [], []
    for cls in (torch.optim.LBFGS, CompactLBFGS):
        x, f = _problem()
        optimizer = cls([x], lr=1.0 if line_search_fn else 0.2, max_iter=5, history_size=3,
                        line_search_fn=line_search_fn)
        count = [0]

        def closure() -> torch.Tensor:
            count[0] += 1
            optimizer.zero_grad()
            loss = f()
            loss.backward()
            return loss

        path, losses = [], []
        for _ in range(6):
            losses.append(float(optimizer.step(closure).detach()))
            path.append(x.detach().clone())
        paths.append(torch.stack(path))
        iterations.append(optimizer.state[x]["n_iter"])
        calls.append((count[0], optimizer.state[x]["func_evals"], losses))
    torch.testing.assert_close(paths[1], paths[0], rtol=1e-9, atol=1e-11)
    assert iterations[1] == iterations[0] > 10
    assert calls[1][0] == calls[1][1] == calls[0][0] - reused
    assert calls[1][2] == pytest.approx(calls[0][2], rel=1e-12)  # losses at each step start
    assert not torch.equal(paths[1][0], paths[1][-1])  # it moved


def test_a_step_re_evaluates_when_the_parameters_were_changed() -> None:
    x, f = _problem()
    optimizer = CompactLBFGS([x], max_iter=3, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        optimizer.zero_grad()
        loss = f()
        loss.backward()
        return loss

    optimizer.step(closure)
    end_loss = float(f().detach())
    with torch.no_grad():
        x.add_(0.5)  # moved by hand between steps: the cached evaluation is stale
        moved_loss = float(f())
    assert float(optimizer.step(closure).detach()) == moved_loss != end_loss


def _resumed_and_straight(form: str, check_loaded) -> tuple[torch.Tensor, torch.Tensor]:
    """Five 4-iteration steps of ``CompactLBFGS(inverse_hessian=form)`` on ``_problem(2)``,
    straight through and with a save / ``torch.load(weights_only=True)`` / fresh-optimizer
    (default form) resume before step 2; ``check_loaded(saved_state, optimizer, x)`` runs
    on the resumed optimizer. Returns the final iterates ``(resumed, straight)``."""
    def run(split: bool) -> torch.Tensor:
        x, f = _problem(seed=2)
        optimizer = CompactLBFGS([x], max_iter=4, history_size=5, line_search_fn="strong_wolfe",
                                 inverse_hessian=form)

        def closure() -> torch.Tensor:
            optimizer.zero_grad()
            loss = f()
            loss.backward()
            return loss

        for step in range(5):
            if split and step == 2:
                buffer = io.BytesIO()
                torch.save({"x": x.detach(), "opt": optimizer.state_dict()}, buffer)
                buffer.seek(0)
                saved = torch.load(buffer, weights_only=True)
                x, f = _problem(seed=2)
                with torch.no_grad():
                    x.copy_(saved["x"])
                optimizer = CompactLBFGS([x], max_iter=4, history_size=5,
                                         line_search_fn="strong_wolfe")
                optimizer.load_state_dict(saved["opt"])
                check_loaded(saved["opt"]["state"][0], optimizer, x)
            optimizer.step(closure)
        assert optimizer.state[x]["inverse_hessian"] == form
        return x.detach()

    resumed, straight = run(True), run(False)
    assert not torch.equal(straight, torch.zeros(12, dtype=F64))
    return resumed, straight


def test_resume_from_state_dict_continues_the_same_iterates() -> None:
    """A resumed optimizer holds exactly the saved state and continues the same iterates.

    The saved tensors are copies, so they round-trip bit for bit. The continued path is
    compared at a tolerance: the resumed buffers start compacted (no spare rows, pairs from
    row 0), so the compact product runs its matrix-vector products on other slices and
    alignments, and BLAS kernels (MKL's in particular) may sum in another order there:
    rounding differences of ~1e-16 that 12 more iterations grow to ~1e-13 (measured on an
    AMD EPYC). 1e-9, as against torch's L-BFGS above, is far below any real divergence
    (restarting the history at the split moves the final iterate by 2e-4 here).
    """
    def check_loaded(saved_state: dict, optimizer: CompactLBFGS, x: torch.Tensor) -> None:
        # Only the live pairs are saved (a full history of 5, no spare rows).
        assert saved_state["pairs"].shape == (2 * 5, 12)
        assert saved_state["R_inv"].shape == saved_state["YY"].shape == (5, 5)
        assert saved_state["first"] == 0
        loaded = optimizer.state_dict()["state"][0]
        for key in ("pairs", "R_inv", "YY", "D", "d", "prev_flat_grad"):
            assert torch.equal(loaded[key], saved_state[key]), key
        assert loaded["n_iter"] == saved_state["n_iter"] == 8

    resumed, straight = _resumed_and_straight("compact", check_loaded)
    torch.testing.assert_close(resumed, straight, rtol=1e-9, atol=1e-11)


def test_bad_line_search_is_rejected() -> None:
    x, f = _problem()
    optimizer = CompactLBFGS([x], line_search_fn="backtracking")
    with pytest.raises(ValueError, match="line_search_fn"):
        optimizer.step(lambda: f())



@pytest.mark.parametrize("form", ["compact", "dense"])
def test_scaled_parameters_follow_the_rescaled_problem(form: str) -> None:
    """``scale_parameters({p: c})`` gives the iterates of plain L-BFGS on ``p' = p / c``
    (either form of the product works in the scaled variables)."""
    scale = torch.tensor([4.0] * 6 + [1.0] * 6, dtype=F64)
    x = torch.full((12,), 0.1, dtype=F64, requires_grad=True)
    head, tail = x[:6], x[6:]  # one parameter, two scales: split it into two leaves
    head = head.detach().clone().requires_grad_(True)
    tail = tail.detach().clone().requires_grad_(True)
    optimizer = CompactLBFGS([head, tail], max_iter=6, history_size=4,
                             line_search_fn="strong_wolfe", inverse_hessian=form)
    optimizer.scale_parameters({head: 4.0})

    x_scaled = (torch.full((12,), 0.1, dtype=F64) / scale).requires_grad_(True)
    reference = CompactLBFGS([x_scaled], max_iter=6, history_size=4,
                             line_search_fn="strong_wolfe", inverse_hessian=form)

    def closure() -> torch.Tensor:
        optimizer.zero_grad()
        loss = _objective(torch.cat([head, tail]), seed=3)
        loss.backward()
        return loss

    def reference_closure() -> torch.Tensor:
        reference.zero_grad()
        loss = _objective(x_scaled * scale, seed=3)
        loss.backward()
        return loss

    for _ in range(4):
        optimizer.step(closure)
        reference.step(reference_closure)
    torch.testing.assert_close(torch.cat([head, tail]).detach(), x_scaled.detach() * scale,
                               rtol=1e-9, atol=1e-11)
    assert optimizer.state[head]["n_iter"] == reference.state[x_scaled]["n_iter"] > 6


def test_scale_parameters_rejects_foreign_tensors_and_bad_scales() -> None:
    x, _ = _problem()
    optimizer = CompactLBFGS([x])
    with pytest.raises(ValueError, match="not this optimizer's params"):
        optimizer.scale_parameters({torch.zeros(2, requires_grad=True): 2.0})
    with pytest.raises(ValueError, match="positive and finite"):
        optimizer.scale_parameters({x: 0.0})


def _bfgs(S: list[torch.Tensor], Y: list[torch.Tensor], g: torch.Tensor) -> torch.Tensor:
    """H g by textbook BFGS (Nocedal & Wright eq. 6.17, H_0 by eq. 6.20), explicit matrices."""
    n = g.numel()
    H = S[0].dot(Y[0]) / Y[0].dot(Y[0]) * torch.eye(n, dtype=g.dtype)
    for s, y in zip(S, Y):
        rho = 1.0 / y.dot(s)
        V = torch.eye(n, dtype=g.dtype) - rho * torch.outer(y, s)
        H = V.T @ H @ V + rho * torch.outer(s, s)
    return H @ g


@pytest.mark.parametrize("form", ["dense", "bfgs"])
def test_dense_products_equal_the_textbook_ones(form: str) -> None:
    """``"dense"`` gives the two-loop recursion over every pair (gamma of the newest pair),
    ``"bfgs"`` explicit BFGS; a step that stores no pair multiplies with those already in."""
    g, hessian = _random_hessian(seed=4)
    n = hessian.shape[0]
    state: dict = {}
    S, Y = [], []
    for step in range(14):
        gradient = torch.randn(n, generator=g, dtype=F64)
        pair = None
        if step % 4 != 3:
            s = torch.randn(n, generator=g, dtype=F64)
            y = hessian @ s + 0.1 * torch.randn(n, generator=g, dtype=F64)
            pair = (s, y, float(s.dot(y)))
            S, Y = S + [s], Y + [y]
        gamma = float(S[-1].dot(Y[-1]) / Y[-1].dot(Y[-1]))
        product = CompactLBFGS._dense_inverse_hessian_times(state, gradient, gamma, form, pair)
        expected = two_loop(S, Y, gradient) if form == "dense" else _bfgs(S, Y, gradient)
        torch.testing.assert_close(product, expected, rtol=1e-10, atol=1e-12)
    assert state["num_pairs"] == len(S) == 11
    assert state["dense"].shape == ((2 if form == "dense" else 1), n, n)


def _fit(form: str, history: int, steps: int = 4, seed: int = 1,
         cls: type = CompactLBFGS) -> tuple[torch.Tensor, torch.optim.Optimizer, torch.Tensor]:
    """``steps`` steps of 5 iterations on ``_objective``: final x, optimizer, x per step."""
    x, f = _problem(seed)
    kwargs = {} if cls is torch.optim.LBFGS else {"inverse_hessian": form}
    optimizer = cls([x], max_iter=5, history_size=history, line_search_fn="strong_wolfe",
                    **kwargs)

    def closure() -> torch.Tensor:
        optimizer.zero_grad()
        loss = f()
        loss.backward()
        return loss

    path = []
    for _ in range(steps):
        optimizer.step(closure)
        path.append(x.detach().clone())
    return x, optimizer, torch.stack(path)


def test_dense_form_follows_torch_lbfgs_until_the_history_is_full() -> None:
    """While no pair is dropped (history 40 > 20 iterations) ``"dense"`` is torch's L-BFGS;
    with a history of 3 torch drops pairs and ``"dense"`` (which keeps them) departs."""
    x, optimizer, dense = _fit("dense", history=40)
    _, reference, torch_path = _fit("dense", history=40, cls=torch.optim.LBFGS)
    torch.testing.assert_close(dense, torch_path, rtol=1e-9, atol=1e-11)
    assert optimizer.state[x]["inverse_hessian"] == "dense"
    assert optimizer.state[x]["n_iter"] == reference.state[reference._params[0]]["n_iter"] > 15
    _, _, short_torch = _fit("dense", history=3, cls=torch.optim.LBFGS)
    _, _, short_dense = _fit("dense", history=3)
    assert (short_dense[-1] - short_torch[-1]).abs().max() > 1e-6
    # BFGS is another method: same start, a different path, a comparable minimum.
    _, _, bfgs = _fit("bfgs", history=40)
    assert (bfgs[1] - dense[1]).abs().max() > 1e-6
    assert float(_objective(bfgs[-1], 1)) == pytest.approx(float(_objective(dense[-1], 1)),
                                                           rel=1e-6)


def test_auto_form_is_dense_up_to_the_documented_size() -> None:
    """``"auto"``: dense iff n <= DENSE_MAX_PARAMETERS_PER_PAIR * history (n = 12 here)."""
    from motionlatent.training.lbfgs import DENSE_MAX_PARAMETERS_PER_PAIR

    smallest_dense = math.ceil(12 / DENSE_MAX_PARAMETERS_PER_PAIR)
    for history, expected in ((smallest_dense, "dense"), (smallest_dense - 1, "compact")):
        x, optimizer, _ = _fit("auto", history=history, steps=1)
        assert optimizer.state[x]["inverse_hessian"] == expected, history
    optimizer = CompactLBFGS([x], inverse_hessian="auto")
    # The coarse_to_fine benchmark's stride-50 level, on the threshold: dense.
    assert optimizer._form(603, 600) == "dense" and optimizer._form(604, 600) == "compact"
    for form in ("compact", "dense", "bfgs"):  # forced, whatever the size
        x, optimizer, _ = _fit(form, history=2, steps=1)
        assert optimizer.state[x]["inverse_hessian"] == form
    with pytest.raises(ValueError, match="inverse_hessian"):
        CompactLBFGS([x], inverse_hessian="full")


@pytest.mark.parametrize("form", ["dense", "bfgs"])
def test_dense_resume_from_state_dict_continues_the_same_iterates(form: str) -> None:
    """A state saved on a dense form resumes in that form with the same matrices, even where
    the new optimizer's own choice would differ, and continues the same iterates."""
    def check_loaded(saved_state: dict, optimizer: CompactLBFGS, x: torch.Tensor) -> None:
        # The new optimizer's own form is the default, compact: the state decides.
        loaded = optimizer.state[x]
        assert loaded["inverse_hessian"] == form
        assert torch.equal(loaded["dense"], saved_state["dense"])

    resumed, straight = _resumed_and_straight(form, check_loaded)
    torch.testing.assert_close(resumed, straight, rtol=1e-9, atol=1e-11)
