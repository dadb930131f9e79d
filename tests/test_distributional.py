"""The distributional variant (quantile loss, CPT of atoms) and fixed-policy agents."""

from __future__ import annotations

import json

import pytest
import torch

from cptmarl.agents.distributional import (
    _pairwise_quantile_huber,
    atom_probs,
    atoms_value,
    mixture_crps,
    mixture_unit_mass_surrogate,
    mixture_value,
    quantile_huber_loss,
    quantile_levels,
)
from cptmarl.cli import main
from cptmarl.cpt import CPTParams, cpt_value
from cptmarl.errors import UserError
from cptmarl.training.config import load_config
from cptmarl.training.runner import Trainer, train

TK92 = {"alpha": 0.88, "beta": 0.88, "lam": 2.25, "gamma": 0.61, "delta": 0.69}


def pairwise_quantile_huber(pred, target, taus, kappa):
    """The textbook O(M M') form, written from the definition."""
    u = target.unsqueeze(-2) - pred.unsqueeze(-1)
    huber = torch.where(u.abs() <= kappa, 0.5 * u**2, kappa * (u.abs() - 0.5 * kappa))
    weight = (taus.unsqueeze(-1) - (u < 0).to(u.dtype)).abs()
    return (weight * huber).mean(-1).sum(-1) / kappa


@pytest.mark.parametrize("kappa", [0.1, 1.0, 7.5])
@pytest.mark.parametrize("m_target", [1, 16, 33])
def test_quantile_loss_matches_pairwise_definition(kappa, m_target):
    g = torch.Generator().manual_seed(3)
    pred = (torch.randn(4, 3, 16, generator=g, dtype=torch.float64) * 5).requires_grad_()
    target = torch.randn(4, 3, m_target, generator=g, dtype=torch.float64) * 5
    target[0, 0, :1] = pred[0, 0, :1].detach()  # a tie (u = 0)
    target[0, 1, :1] = pred[0, 1, :1].detach() + kappa  # on the Huber threshold
    taus = quantile_levels(16).double()
    ours = quantile_huber_loss(pred, target, taus, kappa)
    pred2 = pred.detach().clone().requires_grad_()
    ref = pairwise_quantile_huber(pred2, target, taus, kappa)
    torch.testing.assert_close(ours, ref, rtol=1e-9, atol=1e-9)
    (g_ours,) = torch.autograd.grad((ours * torch.arange(4.0).view(4, 1, 1)).sum(), pred)
    (g_ref,) = torch.autograd.grad((ref * torch.arange(4.0).view(4, 1, 1)).sum(), pred2)
    torch.testing.assert_close(g_ours, g_ref, rtol=1e-9, atol=1e-9)
    # the form compiled updates use (one fused loop instead of a sort and searchsorted)
    pred3 = pred.detach().clone().requires_grad_()
    fused = _pairwise_quantile_huber(pred3, target, taus, kappa)
    torch.testing.assert_close(fused, ref, rtol=1e-9, atol=1e-9)
    (g_fused,) = torch.autograd.grad((fused * torch.arange(4.0).view(4, 1, 1)).sum(), pred3)
    torch.testing.assert_close(g_fused, g_ref, rtol=1e-9, atol=1e-9)


def test_quantile_regression_recovers_the_quantiles():
    """Minimising the loss against samples of U(0, 10) puts atom k near 10 * tau_k."""
    target = torch.linspace(0, 10, 2001).view(1, -1)
    atoms = torch.zeros(1, 8, requires_grad=True)
    opt = torch.optim.Adam([atoms], lr=0.05)
    taus = quantile_levels(8)
    for _ in range(1500):
        opt.zero_grad()
        quantile_huber_loss(atoms, target, taus, 0.05).sum().backward()
        opt.step()
    torch.testing.assert_close(atoms.detach()[0], 10 * taus, atol=0.05, rtol=0)


def test_cpt_of_atoms_is_the_cpt_value_of_the_discrete_lottery():
    """Atoms of a lottery with probabilities in multiples of 1/M: exact CPT value."""
    outcomes, probs = [-10.0, 5.0, 40.0], [0.25, 0.5, 0.25]
    atoms = torch.tensor([40.0, -10, 5, 5, -10, 5, 40, 5]).view(1, 1, 1, 8)  # unsorted
    params = CPTParams(*(torch.tensor(TK92[k]).view(1, 1, 1) for k in TK92))
    got = atoms_value(atoms, params, torch.tensor([[True]]))
    want = cpt_value(outcomes, probs, CPTParams(**TK92))
    assert float(got) == pytest.approx(want, rel=1e-6)
    mean = atoms_value(atoms, params, torch.tensor([[False]]))
    assert float(mean) == pytest.approx(
        sum(o * p for o, p in zip(outcomes, probs, strict=True)), rel=1e-6
    )


def cramer_integral(locs, probs, y, q):
    """The Cramér distance, the integral of (F_P - F_Q)^2, from its definition: both CDFs are
    constant between consecutive support points, so the integral is a finite sum."""
    x = torch.cat([locs, y]).sort().values
    f_p = (probs.unsqueeze(-1) * (locs.unsqueeze(-1) <= x)).sum(0)
    f_q = (q.unsqueeze(-1) * (y.unsqueeze(-1) <= x)).sum(0)
    return ((x[1:] - x[:-1]) * (f_p - f_q)[:-1] ** 2).sum()


def test_mixture_crps_is_the_cramer_distance_plus_a_target_only_term():
    """E_Q CRPS(P, y) = int (F_P - F_Q)^2 + E_Q |Y - Y'| / 2, for random discrete P and Q."""
    g = torch.Generator().manual_seed(5)
    for k, k_target in [(2, 1), (5, 3), (8, 8)]:
        locs = torch.randn(k, generator=g, dtype=torch.float64) * 6
        probs = torch.rand(k, generator=g, dtype=torch.float64).softmax(0)
        y = torch.randn(k_target, generator=g, dtype=torch.float64) * 6
        q = torch.rand(k_target, generator=g, dtype=torch.float64).softmax(0)
        half_spread = (
            0.5 * (q.unsqueeze(0) * q.unsqueeze(1) * (y.unsqueeze(0) - y.unsqueeze(1)).abs()).sum()
        )
        want = cramer_integral(locs, probs, y, q) + half_spread
        got = mixture_crps(locs, probs, y, q)
        assert float(got) == pytest.approx(float(want), abs=1e-12)


def test_mixture_crps_recovers_a_two_point_distribution():
    """Fit to samples of {0 w.p. 0.7, 25 w.p. 0.3}: the locations and probabilities come back,
    the 30% mass included (a quantile critic's atom next to the jump gets almost no signal)."""
    g = torch.Generator().manual_seed(0)
    locs = torch.tensor([[3.0, 8.0, 12.0, 20.0]], requires_grad=True)
    logits = torch.zeros(1, 4, requires_grad=True)
    opt = torch.optim.Adam([locs, logits], lr=0.05)
    decay = torch.optim.lr_scheduler.LinearLR(opt, 1.0, 0.01, 3000)  # average out the noise
    for _ in range(3000):
        y = 25.0 * (torch.rand(256, 1, generator=g) < 0.3).float()
        opt.zero_grad()
        mixture_crps(locs, logits.softmax(-1), y, torch.ones(256, 1)).mean().backward()
        opt.step()
        decay.step()
    p = logits.detach().softmax(-1)[0]
    z = locs.detach()[0]
    assert float(p[z > 12.5].sum()) == pytest.approx(0.3, abs=0.02)
    assert float((p * z).sum()) == pytest.approx(7.5, abs=0.3)
    assert float((p * (z - 25.0 * (z > 12.5)).abs()).sum()) < 0.5  # mass sits on 0 and 25


def test_atom_probs_is_the_softmax_in_value_and_gradient():
    g = torch.Generator().manual_seed(3)
    # large logits too: the max is subtracted, so nothing overflows
    logits = (torch.randn(2, 5, 8, generator=g, dtype=torch.float64) * 30).requires_grad_()
    weights = torch.randn(2, 5, 8, generator=g, dtype=torch.float64)
    ours = atom_probs(logits)
    torch.testing.assert_close(ours, logits.softmax(-1), rtol=1e-12, atol=1e-15)
    (grad_ours,) = torch.autograd.grad((ours * weights).sum(), logits)
    (grad_torch,) = torch.autograd.grad((logits.softmax(-1) * weights).sum(), logits)
    torch.testing.assert_close(grad_ours, grad_torch, rtol=1e-10, atol=1e-13)


def test_unit_mass_steps_are_crps_descent_directions_with_the_mass_divided_out():
    g = torch.Generator().manual_seed(2)
    locs = (torch.randn(3, 6, generator=g, dtype=torch.float64) * 5).requires_grad_()
    logits = torch.randn(3, 6, generator=g, dtype=torch.float64).requires_grad_()
    y = torch.randn(3, 4, generator=g, dtype=torch.float64) * 5
    q = torch.rand(3, 4, generator=g, dtype=torch.float64).softmax(-1)
    crps = mixture_crps(locs, logits.softmax(-1), y, q).sum()
    true_locs, true_logits = torch.autograd.grad(crps, (locs, logits))
    ours_locs, ours_logits = torch.autograd.grad(
        mixture_unit_mass_surrogate(locs, logits, y, q).sum(), (locs, logits)
    )
    p = logits.detach().softmax(-1)
    torch.testing.assert_close(ours_locs, true_locs / p)
    assert (ours_logits.sum(-1).abs() < 1e-9).all()  # centred: no common drift
    assert ((ours_logits * true_logits).sum(-1) > 0).all()  # a descent direction


@pytest.mark.parametrize("rule", ["crps", "unit_mass"])
def test_an_atom_that_died_early_comes_back_only_with_unit_mass(rule):
    """Target {0 w.p. 0.05, 100 w.p. 0.95}; the atom meant for 0 starts at 20 with logit -20
    (probability 2e-9). Plain SGD, as a network's shared weights would see it (Adam on these
    four numbers alone would rescale any consistent gradient): the CRPS gradient cannot move
    the atom (its factor p_k), the unit-mass step can."""
    g = torch.Generator().manual_seed(0)
    locs = torch.tensor([[20.0, 90.0, 95.0, 100.0]], requires_grad=True)
    logits = torch.tensor([[-20.0, 0.0, 0.0, 0.0]], requires_grad=True)
    opt = torch.optim.SGD([locs, logits], lr=0.05)
    for _ in range(2000):
        y = 100.0 * (torch.rand(256, 1, generator=g) < 0.95).float()
        ones = torch.ones(256, 1)
        opt.zero_grad()
        if rule == "crps":
            mixture_crps(locs, logits.softmax(-1), y, ones).mean().backward()
        else:
            mixture_unit_mass_surrogate(locs, logits, y, ones).mean().backward()
        opt.step()
    p, z = logits.detach().softmax(-1)[0], locs.detach()[0]
    low_mass = float(p[z < 50].sum())  # the outcome 0's share of the prediction
    if rule == "crps":
        assert low_mass < 0.01
    else:  # measured 0.052, the atom moving down from 20 (14.8 after 2000 steps)
        assert low_mass == pytest.approx(0.05, abs=0.01)
        assert float(z[0]) < 18.0


def test_cpt_of_a_mixture_is_the_cpt_value_of_the_discrete_lottery():
    outcomes, probs = torch.tensor([40.0, -10.0, 5.0]), torch.tensor([0.2, 0.3, 0.5])
    params = CPTParams(*(torch.tensor(TK92[k]).view(1, 1, 1) for k in TK92))
    got = mixture_value(
        outcomes.view(1, 1, 1, 3), probs.view(1, 1, 1, 3), params, torch.tensor([[True]])
    )
    assert float(got) == pytest.approx(
        cpt_value([40.0, -10.0, 5.0], [0.2, 0.3, 0.5], CPTParams(**TK92)), rel=1e-6
    )
    mean = mixture_value(
        outcomes.view(1, 1, 1, 3), probs.view(1, 1, 1, 3), params, torch.tensor([[False]])
    )
    assert float(mean) == pytest.approx(float((outcomes * probs).sum()), rel=1e-6)


def auction(**kw):
    base = dict(
        env="auction",
        env_kwargs={"n_bidders": 2},
        variant="distributional",
        agents=[TK92, {"policy": "bne"}],
        iterations=3,
        num_envs=16,
        steps_per_iteration=2,
        updates_per_iteration=4,
        batch_size=16,
        hidden=[16, 16],
        n_quantiles=8,
        seeds=[0],
    )
    base.update(kw)
    return load_config(base)


@pytest.mark.parametrize(
    "changes",
    [
        {"critic_input": "own"},
        {"critic_input": "central"},
        {"distribution": "mixture"},
        {"distribution": "mixture", "critic_input": "central"},
        {"distribution": "mixture", "mixture_loss": "unit_mass", "preact_limit": 2.0},
        {"variant": "cpt"},
        {"variant": "maddpg", "agents": ["neutral", {"policy": "bne"}]},
    ],
)
def test_fixed_agent_never_learns_and_follows_its_rule(changes):
    t = Trainer(auction(**changes))
    learner = t.setup.learner
    before = {k: v.clone() for k, v in learner.critic.state_dict().items()}
    actor_before = {k: v.clone() for k, v in learner.actor.state_dict().items()}
    for _ in range(3):
        t.run_iteration()
    if learner.spec.variant == "distributional":  # networks for the learner only
        assert learner.G == 1 and learner.critic.weights[0].shape[0] == 1
    else:  # every agent has networks; group 1 (the fixed bidder) must not move
        for net, old in ((learner.critic, before), (learner.actor, actor_before)):
            for k, v in net.state_dict().items():
                assert torch.equal(v[1], old[k][1]), k
    for k, v in learner.critic.state_dict().items():  # the learner's do move
        assert not torch.equal(v[0], before[k][0]), k
    obs = torch.tensor([0.0, 0.3, 0.9]).view(1, 1, 3, 1).expand(1, 2, 3, 1)
    actions = learner.act(obs, sigma=0.5, generators=t.noise_gens)
    bids = (actions[0, 1, :, 0] + 1) * 50  # bne with 2 bidders: v / 2
    torch.testing.assert_close(bids, torch.tensor([0.0, 15.0, 45.0]))
    assert "loss/critic/bidder_1" not in t.rows[0] and "loss/critic/bidder_0" in t.rows[0]


def test_linear_policy_and_agents_json(tmp_path):
    run = train(auction(agents=[TK92, {"policy": {"linear": 0.25}}]), tmp_path / "r", False)
    agents = json.loads((run / "agents.json").read_text())
    assert agents[1]["risk"] == "fixed" and agents[1]["policy"] == {"linear": 0.25}
    assert agents[0]["risk"] == "cpt" and agents[0]["obs_dim"] == 1


def test_checkpoint_policy_replays_the_source_actor(tmp_path):
    src = train(auction(variant="maddpg", agents="neutral"), tmp_path / "src", False)
    cfg = auction(agents=[TK92, {"policy": {"checkpoint": str(src), "agent": "bidder_1"}}])
    t = Trainer(cfg)
    s = Trainer(auction(variant="maddpg", agents="neutral"))
    from cptmarl.training.io import load_checkpoint

    s.setup.learner.actor.load_state_dict(load_checkpoint(src)["actor"])
    obs = torch.rand(1, 2, 5, 1)
    want = s.setup.learner.act(obs)[0, 1]
    got = t.setup.learner.act(obs, sigma=0.3, generators=t.noise_gens)[0, 1]
    torch.testing.assert_close(got, want)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"n_quantiles": 1}, "n_quantiles must be an integer >= 2"),
        ({"critic_input": "global"}, "critic_input must be one of own, central"),
        ({"n_atoms": 1}, "n_atoms must be an integer >= 2"),
        ({"distribution": "normal"}, "distribution must be one of quantile, mixture"),
        ({"mixture_loss": "mse"}, "mixture_loss must be one of crps, unit_mass"),
        ({"atom_probs": "sparsmax"}, "atom_probs must be one of softmax, sparsemax, entmax15"),
        ({"agents": [TK92, {"policy": "tit-for-tat"}]}, "policy 'tit-for-tat' is unknown"),
        ({"agents": [TK92, {"policy": {"linear": -1}}]}, "linear needs a slope >= 0"),
        ({"agents": [TK92, {"policy": "bne", "lam": 2}]}, "takes only 'policy'"),
        ({"agents": [TK92, {"policy": {"checkpoint": "/nope", "agent": "x"}}]}, "does not exist"),
        ({"agents": [TK92, {"policy": {"checkpoint": "/tmp"}}]}, "checkpoint: RUN_DIR, agent"),
        ({"agents": [{"policy": "bne"}, {"policy": "bne"}]}, "every agent follows a fixed policy"),
        (
            {"env": "spread", "env_kwargs": {"n_agents": 2}, "agents": [TK92, {"policy": "bne"}]},
            "has no named fixed policies",
        ),
    ],
)
def test_bad_distributional_and_policy_settings_are_one_line_errors(changes, message):
    with pytest.raises(UserError, match=message):
        Trainer(auction(**changes))


def test_cli_trains_and_evaluates_the_distributional_variant(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(
        "env: auction\nenv_kwargs: {n_bidders: 2}\nvariant: distributional\n"
        "agents: [tk92, {policy: bne}]\niterations: 2\nnum_envs: 8\nsteps_per_iteration: 2\n"
        "updates_per_iteration: 2\nbatch_size: 8\nhidden: [8]\nn_quantiles: 4\n"
    )
    out = tmp_path / "run"
    assert main(["train", "--config", str(cfg), "--out", str(out), "--quiet"]) == 0
    assert main(["evaluate", str(out)]) == 0
    assert (out / "eval" / "bids.csv").is_file()


def test_stacked_seeds_are_independent():
    """Seed 0 learns the same whether seed 1 or seed 2 is stacked beside it (1e-5)."""

    def rows(seeds):
        t = Trainer(auction(seeds=seeds))
        for _ in range(3):
            t.run_iteration()
        return [r for r in t.rows if r["seed"] == 0]

    for ra, rb in zip(rows([0, 1]), rows([0, 2]), strict=True):
        for k in ra:
            if k.startswith(("reward/", "loss/")):
                assert rb[k] == pytest.approx(ra[k], rel=1e-5, abs=1e-6), k


PWL = [1.94671279, 0.0, 0.69678392, 0.11132902, 2.70977837, -1.70977837, 0.08906833, 0.90467621]


@pytest.mark.parametrize("variant", ["cpt", "observability", "dynamic", "distributional"])
def test_pwl_weighting_trains_in_every_variant(variant):
    pwl = {**TK92, "weighting": "pwl", "pwl_gain": PWL, "pwl_loss": PWL}
    cfg = auction(
        variant=variant,
        agents=[pwl, "neutral"],
        iterations=4,
        adaptive={"freeze_iterations": 1, "update_every": 1, "lr": 10.0, "kappa": 1.0},
    )
    t = Trainer(cfg)
    for _ in range(cfg.iterations):
        t.run_iteration()
    last = t.rows[-1]
    assert all(v == v for v in last.values() if isinstance(v, float))  # no NaN
    if variant == "dynamic":  # alpha and lambda adapt, the weighting has nothing to adapt
        assert last["cpt/bidder_0/alpha"] != pytest.approx(0.88, abs=1e-7)
        assert last["cpt/bidder_0/gamma"] == pytest.approx(0.61)


def test_pwl_agents_must_share_their_lists():
    other = [0.5, 0.0, 1.5, -0.5, 0.5]
    agents = [
        {**TK92, "weighting": "pwl", "pwl_gain": PWL, "pwl_loss": PWL},
        {**TK92, "weighting": "pwl", "pwl_gain": other, "pwl_loss": PWL},
    ]
    with pytest.raises(UserError, match="must share pwl_gain and pwl_loss"):
        Trainer(auction(variant="cpt", agents=agents))


def test_reference_point_reaches_the_learner():
    agents = [{**TK92, "ref": 10.0}, {"policy": "bne"}]
    t = Trainer(auction(agents=agents))
    ref = t.setup.learner.profiles.params.ref
    assert torch.equal(ref.view(-1), torch.tensor([10.0, 0.0]))
    t.run_iteration()
    assert Trainer(auction()).setup.learner.profiles.params.ref == 0.0  # fast path kept


def test_checkpoint_policy_of_a_fixed_agent_is_refused(tmp_path):
    src = train(auction(), tmp_path / "src", False)  # bidder_1 follows bne there
    spec = {"checkpoint": str(src), "agent": "bidder_1"}
    with pytest.raises(UserError, match="follows a fixed policy there"):
        Trainer(auction(agents=[TK92, {"policy": spec}]))
    with pytest.raises(UserError, match="has no agent 'bidder_7'"):
        Trainer(auction(agents=[TK92, {"policy": {**spec, "agent": "bidder_7"}}]))


def test_cli_variant_choices_match_the_config():
    from cptmarl.commands.train import VARIANTS as CLI_VARIANTS
    from cptmarl.training.config import VARIANTS as CONFIG_VARIANTS

    assert CLI_VARIANTS == CONFIG_VARIANTS


def test_sparsemax_projects_onto_the_simplex_with_exact_zeros():
    from cptmarl.agents.distributional import atom_probs, sparsemax

    z = torch.tensor([[1.0, 0.0, -1.0], [0.5, 0.4, -1.0], [0.1, 0.1, 0.1]])
    want = torch.tensor([[1.0, 0.0, 0.0], [0.55, 0.45, 0.0], [1 / 3, 1 / 3, 1 / 3]])
    torch.testing.assert_close(sparsemax(z), want)
    torch.testing.assert_close(atom_probs(z, "sparsemax"), want)
    x = torch.randn(64, 8, generator=torch.Generator().manual_seed(0)) * 2
    p = sparsemax(x)
    assert (p >= 0).all() and torch.allclose(p.sum(-1), torch.ones(64))
    assert (p == 0).any() and ((p > 0).sum(-1) >= 1).all()
    # the Euclidean projection: no point of the simplex is nearer (checked against random ones)
    other = torch.distributions.Dirichlet(torch.ones(8)).sample((64, 256))
    near = (p - x).pow(2).sum(-1, keepdim=True)
    assert (near <= (other - x.unsqueeze(1)).pow(2).sum(-1) + 1e-6).all()


def test_entmax15_sums_to_one_with_exact_zeros_and_finite_gradients():
    """``tau`` against a bisection of ``sum relu(z - tau)**2 = 1``; a finite gradient everywhere
    (the sqrt of a clamped 0 once gave NaN)."""
    from cptmarl.agents.distributional import atom_probs, entmax15

    z = (torch.randn(256, 8, generator=torch.Generator().manual_seed(1)) * 3).double()
    p = entmax15(z)
    lo, hi = z.min(-1).values - 1.0, z.max(-1).values
    for _ in range(80):
        mid = (lo + hi) / 2
        over = (z - mid.unsqueeze(-1)).clamp(min=0).pow(2).sum(-1) > 1
        lo, hi = torch.where(over, mid, lo), torch.where(over, hi, mid)
    want = (z - lo.unsqueeze(-1)).clamp(min=0).pow(2)
    torch.testing.assert_close(p, want, atol=1e-9, rtol=0)
    assert (p == 0).any() and torch.allclose(p.sum(-1), torch.ones(256, dtype=z.dtype))
    torch.testing.assert_close(atom_probs(z, "entmax15"), p)
    # two equal logits far above the rest: 1/2 each, the rest exactly 0
    torch.testing.assert_close(entmax15(torch.tensor([4.0, 4.0, 0.0])), torch.tensor([0.5, 0.5, 0]))
    x = z.float().requires_grad_()
    (entmax15(x) * torch.randn(256, 8, generator=torch.Generator().manual_seed(2))).sum().backward()
    assert torch.isfinite(x.grad).all() and (x.grad != 0).any()


def test_sparsemax_gradient_is_the_projection_jacobian():
    """On the support S: d p_i / d z_j = [i = j] - 1/|S|; zero off it."""
    from cptmarl.agents.distributional import sparsemax

    z = torch.tensor([0.5, 0.4, 0.35, -1.0], dtype=torch.float64, requires_grad=True)
    jac = torch.autograd.functional.jacobian(sparsemax, z)
    support = sparsemax(z).detach() > 0
    k = int(support.sum())
    want = torch.zeros(4, 4, dtype=torch.float64)
    idx = support.nonzero().flatten()
    for i in idx:
        for j in idx:
            want[i, j] = (1.0 if i == j else 0.0) - 1.0 / k
    torch.testing.assert_close(jac, want)
