"""swarmrt.diffusion: U-Net shapes, schedule, DDPM/DDIM samplers (exact-score Gaussian), a tiny trained model."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from swarmrt.diffusion.ddpm import GaussianDiffusion, cosine_betas, ddim_timesteps  # noqa: E402
from swarmrt.diffusion.unet import TemporalUNet  # noqa: E402


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


class ExactGaussianEps(torch.nn.Module):
    """The optimal eps for data x0 ~ N(mu, s^2) per element, mu given as the condition (B, C)."""

    def __init__(self, s: float) -> None:
        super().__init__()
        self.s, self.diff = s, None

    def embed_cond(self, cond):
        return cond

    def forward(self, x, k, cond=None, local=None, cond_e=None):
        ab = self.diff.abar[k][:, None, None]
        return torch.sqrt(1 - ab) * (x - torch.sqrt(ab) * cond_e[:, None, :]) / (ab * self.s**2 + 1 - ab)


def exact(s: float = 1.0, cls=GaussianDiffusion) -> GaussianDiffusion:
    net = ExactGaussianEps(s)
    d = cls(net)
    net.diff = d
    return d


@pytest.mark.parametrize("T", [1, 5, 8, 12])
def test_unet_shapes(T):
    net = TemporalUNet(3, cond_dim=7, local_dim=2, width=16)
    x, k = torch.randn(4, T, 3), torch.tensor([0, 5, 19, 3])
    out = net(x, k, cond=torch.randn(4, 7), local=torch.randn(4, T, 2))
    assert out.shape == (4, T, 3)
    e = net.embed_cond(torch.randn(4, 7))
    assert e.shape == (4, 16)
    with pytest.raises(ValueError, match="local"):
        net(x, k, cond=torch.randn(4, 7), local=torch.randn(4, T, 3))
    with pytest.raises(ValueError, match="cond"):
        net(x, k, cond=torch.randn(4, 6), local=torch.randn(4, T, 2))
    plain = TemporalUNet(2, width=8)
    assert plain(torch.randn(3, T, 2), torch.zeros(3, dtype=torch.long)).shape == (3, T, 2)


def test_schedule_and_timesteps():
    b = cosine_betas(20)
    assert b.shape == (20,) and np.all((b > 0) & (b <= 0.999)) and np.all(np.diff(b) >= 0)
    assert np.prod(1 - b) < 1e-2 and b.max() == 0.8  # x_{K-1}: signal std < 0.05
    assert ddim_timesteps(20, 20) == list(range(19, -1, -1))
    assert ddim_timesteps(20, 5) == [19, 14, 10, 5, 0]
    assert ddim_timesteps(20, 1) == [19]
    with pytest.raises(ValueError):
        ddim_timesteps(20, 0)
    with pytest.raises(ValueError):
        ddim_timesteps(20, 21)


def test_ddim_full_eta1_is_ddpm_draw_for_draw():
    d = exact(0.5)
    mu = torch.tensor([[1.0, -2.0], [0.0, 3.0]])

    def run(**kw):
        return d.sample(mu, 16, (8, 2), generator=torch.Generator().manual_seed(3), **kw)

    a = run(sampler="ddpm")
    assert a.shape == (2, 16, 8, 2)
    assert torch.allclose(a, run(sampler="ddim", steps=20, eta=1.0), atol=1e-4)
    assert (a - run(sampler="ddim", steps=20, eta=0.5)).abs().max() > 0.05  # a wrong eta is caught
    assert (a - run(sampler="ddim", steps=19, eta=1.0)).abs().max() > 0.05


class ShiftedSchedule(GaussianDiffusion):
    """A deliberately mis-indexed DDPM (posterior coefficients of step k-1 used at step k)."""

    def __init__(self, net):
        super().__init__(net)
        for n in ("post_c0", "post_c1", "post_std"):
            setattr(self, n, torch.roll(getattr(self, n), 1))


def test_samplers_recover_gaussian_with_exact_eps():
    """With the exact eps of N(mu, 1), every sampler returns mean mu; DDPM / DDIM-20 spread within 12 % of 1
    (K = 20 with the posterior variance under-disperses by ~10 %; DDIM-5 by ~25 %); a mis-indexed schedule fails."""
    mu = torch.tensor([[1.0, -0.5]])
    for kw, lo in [({"sampler": "ddpm"}, 0.88), ({"steps": 20, "eta": 1.0}, 0.88), ({"steps": 20}, 0.9),
                   ({"steps": 5}, 0.7)]:  # fmt: skip
        x = exact(1.0).sample(mu, 4000, (2, 2), generator=torch.Generator().manual_seed(0), **kw)
        m, s = x.mean((0, 1, 2)), x.std((0, 1, 2))
        assert torch.allclose(m, mu[0], atol=0.05), (kw, m)
        assert torch.all((s > lo) & (s < 1.05)), (kw, s)
    x = exact(1.0, ShiftedSchedule).sample(
        mu, 4000, (2, 2), sampler="ddpm", generator=torch.Generator().manual_seed(0)
    )
    m, s = x.mean((0, 1, 2)), x.std((0, 1, 2))
    assert not (torch.allclose(m, mu[0], atol=0.05) and torch.all((s > 0.88) & (s < 1.05)))


def test_ddim_eta0_deterministic_given_noise():
    d = GaussianDiffusion(TemporalUNet(3, cond_dim=4, width=8))
    cond, x0 = torch.randn(2, 4), torch.randn(2, 3, 8, 3)
    a = d.sample(cond, x_init=x0, steps=5, generator=torch.Generator().manual_seed(1))
    b = d.sample(cond, x_init=x0, steps=5, generator=torch.Generator().manual_seed(2))
    assert torch.equal(a, b)
    c = d.sample(cond, x_init=x0 + 1, steps=5)
    assert not torch.allclose(a, c)
    e1 = d.sample(cond, 3, (8, 3), steps=5, eta=1.0, generator=torch.Generator().manual_seed(1))
    e2 = d.sample(cond, 3, (8, 3), steps=5, eta=1.0, generator=torch.Generator().manual_seed(1))
    assert torch.equal(e1, e2)  # seeded generator: reproducible
    with pytest.raises(ValueError, match="sampler"):
        d.sample(cond, 1, (8, 3), sampler="euler")


def test_trained_toy_loss_decreases_and_samplers_agree():
    """Conditional toy x0 = c + 0.3 z (T = 8, C = 1), c ~ U(-1, 1): the eps-MSE falls, and DDPM and DDIM
    (K steps, eta = 1) sample the same conditional law (mean ~ c, same spread, small two-sample KS)."""
    from scipy.stats import ks_2samp

    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    d = GaussianDiffusion(TemporalUNet(1, cond_dim=1, width=16), clip=5.0)
    opt = torch.optim.Adam(d.parameters(), lr=3e-3)
    losses = []
    for _ in range(300):
        c = torch.rand(128, 1, generator=g) * 2 - 1
        x0 = c[:, None, :] + 0.3 * torch.randn(128, 8, 1, generator=g)
        loss = d.loss(x0, c, generator=g)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert np.mean(losses[-50:]) < 0.7 * np.mean(losses[:10])
    d.eval()
    c = torch.tensor([[0.5]])
    a = (
        d.sample(c, 1000, (8, 1), sampler="ddpm", generator=torch.Generator().manual_seed(1))
        .flatten()
        .numpy()
    )
    b = (
        d.sample(c, 1000, (8, 1), steps=20, eta=1.0, generator=torch.Generator().manual_seed(2))
        .flatten()
        .numpy()
    )
    for x in (a, b):
        assert abs(x.mean() - 0.5) < 0.1 and 0.15 < x.std() < 0.45
    assert ks_2samp(a, b).statistic < 0.05
    shifted = a + 0.1  # a sampler off by 1/3 of the spread would be caught
    assert ks_2samp(shifted, b).statistic > 0.05
