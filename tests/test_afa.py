"""AFA's fast form is the same function as the textbook cross-attention, with the same parameters."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from pvr_gym.baselines import AFAExtractor, AttentiveFeatureAggregation


def _perturbed_afa(token_dim: int, embed_dim: int, heads: int, queries: int, seed: int) -> AttentiveFeatureAggregation:
    """An AFA whose every parameter (LayerNorm affine and both biases included) is far from its init."""
    torch.manual_seed(seed)
    afa = AttentiveFeatureAggregation(token_dim, embed_dim, heads, queries)
    with torch.no_grad():
        for p in afa.parameters():
            p.add_(torch.randn_like(p) * (0.1 if p.ndim > 1 else 1.0))
    return afa


def _grads(loss: torch.Tensor, inputs: list[torch.Tensor]) -> list[torch.Tensor]:
    grads = torch.autograd.grad(loss, inputs, allow_unused=True)
    return [torch.zeros_like(x) if g is None else g for g, x in zip(grads, inputs, strict=True)]


@pytest.mark.parametrize("layout", ["cells", "channels"])
@pytest.mark.parametrize("heads, queries, embed", [(1, 1, 32), (4, 1, 256), (8, 2, 64), (2, 3, 48)])
def test_fast_afa_equals_the_reference_form_outputs_gradients_attention(heads, queries, embed, layout):
    """On both token layouts: 49 cells of 96 channels, or (``token_layout="channels"``) 96 channel tokens of 49."""
    from pvr_gym.encoders import arrange_tokens

    tokens = arrange_tokens(torch.randn(5, 49, 96) * 3 + 1.5, layout)  # off-centre, large: LayerNorm's work matters
    n, c = tokens.shape[1:]
    afa = _perturbed_afa(c, embed, heads, queries, seed=heads * 10 + queries)
    weights = torch.randn(5, embed * queries)

    t_fast = tokens.clone().requires_grad_()
    out_fast = afa(t_fast)
    attn_fast = afa.last_attention
    g_fast = _grads((out_fast * weights).sum(), [t_fast, *afa.parameters()])

    t_ref = tokens.clone().requires_grad_()
    out_ref = afa.reference_forward(t_ref)
    attn_ref = afa.last_attention
    g_ref = _grads((out_ref * weights).sum(), [t_ref, *afa.parameters()])

    assert out_fast.shape == out_ref.shape == (5, embed * queries)
    assert attn_fast.shape == attn_ref.shape == (5, heads, queries, n)
    # Equal to 1e-5 of the output's scale (float32 sums in another order: ~1e-7 to 1e-6 seen).
    assert float((out_fast - out_ref).abs().max()) <= 1e-5 * max(1.0, float(out_ref.abs().max()))
    torch.testing.assert_close(attn_fast, attn_ref, rtol=1e-5, atol=1e-6)
    names = ["tokens", *(n for n, _ in afa.named_parameters())]
    for name, a, b in zip(names, g_fast, g_ref, strict=True):
        # The key bias cancels in the softmax: its true gradient is 0 (the reference form's is rounding noise).
        scale = max(float(b.abs().max()), 1.0)
        assert float((a - b).abs().max()) <= 1e-5 * scale, name


def test_fast_afa_is_not_the_reference_with_a_plausible_bug():
    """The check above can fail: dropping LayerNorm's gain from the folded key breaks the equality."""
    afa = _perturbed_afa(32, 16, 2, 1, seed=0)
    tokens = torch.randn(3, 9, 32)
    ref = afa.reference_forward(tokens)
    with torch.no_grad():
        afa.norm.weight.fill_(1.0)
    assert not torch.allclose(afa(tokens), ref, atol=1e-3)


def test_a_saved_afa_policy_loads_and_acts_as_the_reference_form(tmp_path):
    """Policies keep their parameters (same names, same shapes) and act the same through either form."""
    from pvr_gym.baselines import TrainConfig, load_policy, save_policy
    from pvr_gym.baselines.bc import make_policy

    space = gym.spaces.Dict(
        {
            "tokens": gym.spaces.Box(-np.inf, np.inf, (49, 64), np.float32),
            "proprio": gym.spaces.Box(-np.inf, np.inf, (4,), np.float32),
            "te": gym.spaces.Box(-1, 1, (8,), np.float32),
        }
    )
    cfg = TrainConfig(head="afa", temporal="te", net_arch=(32,), head_kwargs={"embed_dim": 32, "num_heads": 4})
    torch.manual_seed(0)
    policy = make_policy(space, cfg)
    afa = policy.features_extractor.afa
    assert sorted(n for n, _ in afa.named_parameters()) == [
        "key.bias",
        "key.weight",
        "norm.bias",
        "norm.weight",
        "out.bias",
        "out.weight",
        "query",
        "value.bias",
        "value.weight",
    ]
    with torch.no_grad():
        for p in policy.parameters():
            p.add_(torch.randn_like(p) * 0.1)
    save_policy(tmp_path, policy, cfg)
    loaded, _, _ = load_policy(tmp_path)
    obs = {
        k: torch.as_tensor(
            np.stack(
                [space[k].sample() * 0 + np.random.default_rng(i).normal(size=space[k].shape) for i in range(6)]
            ).astype(np.float32)
        )
        for k in space.spaces
    }
    with torch.no_grad():
        fast = loaded.get_distribution(obs).distribution.mean
        extractor = loaded.features_extractor
        extractor.afa.forward, saved = extractor.afa.reference_forward, extractor.afa.forward
        reference = loaded.get_distribution(obs).distribution.mean
        extractor.afa.forward = saved
    torch.testing.assert_close(fast, reference, rtol=1e-5, atol=1e-6)


def test_afa_extractor_runs_both_forms_on_request():
    space = gym.spaces.Dict({"tokens": gym.spaces.Box(-1, 1, (4, 8), np.float32)})
    with pytest.raises(ValueError, match="unknown AFA implementation 'slow'; valid: fast, reference"):
        AFAExtractor(space, embed_dim=8, num_heads=2, implementation="slow")
    fast = AFAExtractor(space, embed_dim=8, num_heads=2)
    ref = AFAExtractor(space, embed_dim=8, num_heads=2, implementation="reference")
    ref.load_state_dict(fast.state_dict())
    obs = {"tokens": torch.randn(3, 4, 8)}
    torch.testing.assert_close(fast(obs), ref(obs), rtol=1e-5, atol=1e-6)
