"""Memory bank, projection and the contrastive loss variants."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from miscgrasp_drake.learning.contrastive import ContrastiveModule, NNMemoryBank
from miscgrasp_drake.learning.networks import net_config

torch.set_num_threads(1)  # the CI machine has 2 shared cores; 1 thread avoids contention


def test_memory_bank_fifo_order_and_wraparound():
    bank = NNMemoryBank(size=5, dim=2)
    vecs = F.normalize(torch.randn(7, 2), dim=1)
    bank.update(vecs[:3])
    assert torch.allclose(bank.bank[:3], vecs[:3]) and int(bank.ptr) == 3
    assert int(bank.filled) == 3
    bank.update(vecs[3:7])  # writes slots 3, 4, then wraps to 0, 1 (the oldest)
    expected = torch.stack([vecs[5], vecs[6], vecs[2], vecs[3], vecs[4]])
    assert torch.allclose(bank.bank, expected)
    assert int(bank.ptr) == 2 and int(bank.filled) == 5


def test_memory_bank_normalises_and_detaches():
    bank = NNMemoryBank(size=4, dim=3)
    z = torch.tensor([[3.0, 0.0, 4.0]], requires_grad=True)
    bank.update(z)
    assert torch.allclose(bank.bank[0], torch.tensor([0.6, 0.0, 0.8]))
    assert not bank.bank.requires_grad


def test_nearest_neighbour_is_exact_on_a_toy_bank():
    bank = NNMemoryBank(size=4, dim=2)
    entries = torch.tensor([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    bank.update(entries)
    queries = torch.tensor([[0.9, 0.2], [0.1, 5.0], [-2.0, -1.0], [0.3, -0.9]])
    nn = bank.nearest(queries)
    assert torch.equal(nn, entries[[0, 1, 2, 3]])
    # Cosine, not Euclidean: a long vector close in angle wins over a near short one.
    assert torch.equal(bank.nearest(torch.tensor([[10.0, 1.0]])), entries[[0]])


def _features(b=2, res=16, seed=0):
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(b, c, res // s, res // s, res // s, generator=g, requires_grad=True)
            for c, s in ((32, 2), (64, 4), (128, 8))]


@pytest.mark.parametrize("mode", ["nnclr", "nn", "infonce", "intra-scene"])
@pytest.mark.parametrize("levels", ["all", "top"])
def test_loss_variants_are_finite_and_reach_the_features(mode, levels):
    cfg = net_config("miscgrasp", resolution=16, contrast=mode, contrast_levels=levels,
                     bank_size=64)
    module = ContrastiveModule(cfg, [32, 64, 128])
    assert module.head[0].in_features == (224 if levels == "all" else 128)
    feats = _features()
    pts = torch.rand(2, 6, 3) * 15
    labels = torch.tensor([[1, 1, 1, 0, 0, 0], [1, 0, 1, 0, 1, 0.0]])
    loss, z = module.loss(feats, pts, labels)
    assert torch.isfinite(loss) and z.shape == (6, 128) and not z.requires_grad
    loss.backward()
    used = feats if levels == "all" else feats[-1:]
    assert all(f.grad is not None and f.grad.abs().sum() > 0 for f in used)
    module.update(z)
    if module.bank is not None:
        assert int(module.bank.filled) == 6
        assert torch.allclose(module.bank.bank[:6], F.normalize(z, dim=1))


def test_nn_loss_is_minus_mean_cosine_to_the_bank_neighbour():
    cfg = net_config("miscgrasp-cosine", resolution=16, bank_size=8)
    module = ContrastiveModule(cfg, [32, 64, 128])
    feats = [f.detach() for f in _features(b=1)]
    pts = torch.rand(1, 4, 3) * 15
    labels = torch.ones(1, 4)
    z = module.embed(feats, pts)[0]
    module.update(z)  # every embedding is now its own nearest neighbour
    loss, _ = module.loss(feats, pts, labels)
    assert loss.item() == pytest.approx(-1.0, abs=1e-5)


def test_no_positives_gives_zero_loss():
    module = ContrastiveModule(net_config("miscgrasp", resolution=16, bank_size=8), [32, 64, 128])
    loss, z = module.loss(_features(b=1), torch.rand(1, 3, 3) * 15, torch.zeros(1, 3))
    assert loss.item() == 0.0 and z.shape[0] == 0


def test_bank_lookup_skips_the_query_scene_and_spread_detects_collapse():
    from miscgrasp_drake.learning.contrastive import embedding_spread

    bank = NNMemoryBank(size=4, dim=2)
    entries = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.8, 0.6], [0.0, -1.0]])
    bank.update(entries, torch.tensor([7, 3, 5, 3]))
    q = torch.tensor([[1.0, 0.05], [1.0, 0.05]])
    # Its own earlier copy (scene 7) is the nearest; skipping scene 7 gives scene 5's entry.
    assert torch.equal(bank.nearest(q), entries[[0, 0]])
    assert torch.equal(bank.nearest(q, torch.tensor([7, 5])), entries[[2, 0]])
    # One direction for every positive: no spread; random directions: about 1/sqrt(D).
    assert float(embedding_spread(torch.ones(10, 8))) < 1e-6
    spread = float(embedding_spread(torch.randn(4000, 64)))
    assert abs(spread - 64 ** -0.5) < 0.01


def test_module_passes_scene_ids_to_the_bank():
    cfg = net_config("miscgrasp", resolution=16, bank_size=8)
    module = ContrastiveModule(cfg, [32, 64, 128], other_scenes_only=True)
    labels = torch.tensor([[1, 1, 0], [1, 0, 0.0]])
    loss, z = module.loss(_features(), torch.rand(2, 3, 3) * 15, labels,
                          scene=torch.tensor([4, 9]))
    assert z.shape[0] == 3 and module.last_scene.tolist() == [4, 4, 9]
    module.update(z, module.last_scene)
    assert module.bank.scene[:3].tolist() == [4, 4, 9] and module.bank.scene[3] == -1


def _loss_on_fixed_embeddings(mode, z_pos, z_neg, bank):
    """The loss of ``mode`` with the projection head replaced by fixed embeddings."""
    cfg = net_config("miscgrasp", resolution=16, contrast=mode, bank_size=len(bank),
                     embed_dim=z_pos.shape[1])
    module = ContrastiveModule(cfg, [32, 64, 128])
    module.bank.update(bank)
    z_all = torch.cat([z_pos, z_neg])[None]
    module.embed = lambda *a, **k: z_all
    labels = torch.cat([torch.ones(len(z_pos)), torch.zeros(len(z_neg))])[None]
    return module.loss(None, torch.zeros(1, len(labels[0]), 3), labels)[0]


def test_nnclr_is_infonce_with_the_bank_neighbour_as_query_over_the_batch():
    g = torch.Generator().manual_seed(0)
    z_pos, z_neg = torch.randn(3, 8, generator=g), torch.randn(2, 8, generator=g)
    bank = F.normalize(torch.randn(6, 8, generator=g), dim=1)
    loss = _loss_on_fixed_embeddings("nnclr", z_pos, z_neg, bank)
    nn = bank[(F.normalize(z_pos, dim=1) @ bank.T).argmax(1)]
    keys = F.normalize(torch.cat([z_pos, z_neg]), dim=1)
    logits = nn @ keys.T / 0.1
    expected = -(logits.log_softmax(1)[torch.arange(3), torch.arange(3)]).mean()
    assert loss.item() == pytest.approx(expected.item(), rel=1e-5)


def test_collapse_minimises_the_cosine_form_but_not_nnclr():
    """Every positive on one direction: the paper's −cos form reaches its minimum −1 (the
    collapse measured in training); for NNCLR it is the chance level log(M), far above the
    loss of spread-out embeddings that match their neighbours."""
    one = F.normalize(torch.ones(1, 8), dim=1)
    collapsed = one.repeat(4, 1)
    assert _loss_on_fixed_embeddings("nn", collapsed, torch.zeros(0, 8), one).item() == \
        pytest.approx(-1.0, abs=1e-5)
    assert _loss_on_fixed_embeddings("nnclr", collapsed, torch.zeros(0, 8), one).item() == \
        pytest.approx(np.log(4), rel=1e-4)
    spread = torch.eye(8)[:4]
    assert _loss_on_fixed_embeddings("nnclr", spread, torch.zeros(0, 8), spread).item() < 0.01
